"""The browser task editor (viser): a therapist builds a task from the asset library without code.

    from studio.editor import EditorServer, EditorSession, TaskFolder
    session = EditorSession(TaskFolder("rehab-tasks"), tasks.templates.make("painting_wall"), "painting.json")
    server = EditorServer(session, host="127.0.0.1", port=8080).start()   # server.url
    ...
    server.stop()

Modules: `session` (state without the browser: the `tasks.TaskEditor` history, selection, snapping,
files), `app` (the page: panels and scene), `scene_view` (room, robot, stance, object nodes),
`checks` (validation, collisions, reach, off the GUI thread), `preview` (MuJoCo run with a
scripted patient), `snapping`, `storage` (task folder, autosave), `mjgeom` (MuJoCo geoms in
viser), `auth` (the token gate for non-loopback binding), `server` (wiring). `rehab-studio edit`
starts it (`studio.commands.edit`).
"""

from studio.editor.server import EditorServer
from studio.editor.session import EditorSession
from studio.editor.storage import TaskFolder

__all__ = ["EditorServer", "EditorSession", "TaskFolder"]
