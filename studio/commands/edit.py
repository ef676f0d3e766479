"""`rehab-studio edit [TASK.json] [--template NAME] [--port N] [--host H] [--tasks-dir DIR]`:
the browser task editor."""

from __future__ import annotations

import time
from pathlib import Path

DEFAULT_TASKS_DIR = "rehab-tasks"


def register(subparsers) -> None:
    parser = subparsers.add_parser(
        "edit", help="build a therapy task in the browser (3-D editor)",
        description="Serve the task editor on http://HOST:PORT. Binding to an interface other than "
                    "loopback needs the access token printed at start (part of the URL).")
    parser.add_argument("task", nargs="?", help="task file to open (created on first save if missing)")
    parser.add_argument("--template", metavar="NAME", help="start from this template (rehab-studio templates)")
    parser.add_argument("--port", type=int, default=8080, help="port (default 8080)")
    parser.add_argument("--host", default="127.0.0.1",
                        help="interface to listen on (default 127.0.0.1; others require the printed token)")
    parser.add_argument("--tasks-dir", metavar="DIR",
                        help=f"server-side folder for task files (default: the task's folder, else ./{DEFAULT_TASKS_DIR})")
    parser.add_argument("--no-autosave", action="store_true", help="do not autosave to DIR/.autosave/")
    parser.set_defaults(run=run)


def _initial(args):
    """(task or None, tasks folder, file name) from the arguments."""
    import tasks

    from studio.commands._input import template_task

    path = Path(args.task) if args.task else None
    folder = Path(args.tasks_dir) if args.tasks_dir else (path.parent if path else Path(DEFAULT_TASKS_DIR))
    if path is not None and args.tasks_dir and path.parent.resolve() != folder.resolve():
        raise ValueError(f"task: {path} is not in --tasks-dir {folder}")
    if (path is not None or args.tasks_dir) and not folder.is_dir():  # only the default folder is created
        option = "--tasks-dir" if args.tasks_dir else "task"
        raise ValueError(f"{option} {args.tasks_dir or path}: the folder {folder} does not exist")
    if path is not None and path.is_dir():
        raise ValueError(f"task {path}: is a folder, give a task file name (e.g. {path / 'task.json'})")
    if path is not None and path.exists():
        if args.template:
            raise ValueError("--template: cannot be combined with an existing task file")
        return tasks.load(path), folder, path.name
    task = template_task(args.template) if args.template else None
    return task, folder, (path.name if path else (f"{args.template}.json" if args.template else None))


def run(args) -> int:
    if not 0 <= args.port <= 65535:
        raise ValueError(f"--port: must be between 0 and 65535 (got {args.port})")
    from studio.editor.server import EditorServer
    from studio.editor.session import EditorSession
    from studio.editor.storage import TaskFolder

    task, folder, file_name = _initial(args)
    session = EditorSession(TaskFolder(folder), task, file_name,
                            autosave_delay_s=None if args.no_autosave else 2.0)
    try:
        server = EditorServer(session, host=args.host, port=args.port).start()  # a busy port: PortInUse, exit 2
    except BaseException:
        session.close()
        raise
    try:  # from here on, Ctrl+C (even during the first lines) stops the server cleanly
        print(f"Rehab Studio editor: {server.url}", flush=True)
        if server.gated:
            print("  listening beyond this machine: the link above carries the access token; "
                  "anyone without it is refused.", flush=True)
        print(f"  task folder: {session.folder.root}  (Ctrl+C to stop)", flush=True)
        if session.pending_autosave is not None:
            print(f"  an autosave newer than the saved file is waiting: {session.pending_autosave} "
                  "(the page offers to restore it)", flush=True)
        while True:
            time.sleep(3600)
    except KeyboardInterrupt:
        pass
    finally:
        server.stop()
        _let_threads_finish(timeout_s=15.0)
    return 0


def _let_threads_finish(timeout_s: float) -> None:
    """Wait (bounded) for the server's threads to end before the interpreter does: under load viser's
    loop or a running check can outlive stop()'s own short joins, and a daemon thread still printing
    at interpreter shutdown aborts the process instead of exiting 0."""
    import threading

    deadline = time.monotonic() + timeout_s
    for thread in threading.enumerate():
        if thread is not threading.main_thread():
            thread.join(max(0.0, deadline - time.monotonic()))
