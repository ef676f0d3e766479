"""The browser task editor (viser): a therapist builds a task from the asset library without code.

    from studio.editor import EditorServer, EditorSession, TaskFolder
    session = EditorSession(TaskFolder("rehab-tasks"), tasks.templates.make("painting_wall"), "painting.json")
    server = EditorServer(session, host="127.0.0.1", port=8080).start()   # server.url
    ...
    server.stop()

Modules: `session` (state without the browser: the `tasks.TaskEditor` history, selection, snapping,
files), `app` (the page: the panels wired by one refresh table), one module per tab
(`library_panel`, `scene_panel`, `object_panel`, `task_panel` with `goal_panel`, `checks_panel`,
`preview`, `files_panel`), `scene_view` (room, robot, stance, object nodes, the gizmo), `fields`
(number fields, degrees, refusals in words), `placement` (where a new item goes), `spec_view` (the
typed document for the page's reads), `checks` (validation, collisions, reach, off the GUI
thread), `snapping`, `storage` (task folder, autosave), `mjgeom` (the compiled scene's geoms in viser), `auth`
(the token gate for non-loopback binding), `server` (wiring). `rehab-studio edit` starts it
(`studio.commands.edit`).
"""

from studio.editor.server import EditorServer
from studio.editor.session import EditorSession
from studio.editor.storage import TaskFolder

__all__ = ["EditorServer", "EditorSession", "TaskFolder"]
