"""Editor speed: loading a 200-object task, and the server's time per edit operation.

    python benchmarks/editor.py [--objects 200] [--no-browser]

Prints
- load (server): opening the saved file in a running editor: parse + validate, replace the document,
  build the scene nodes of every object, the outliner and the inspector;
- load (browser): the same Open seen from a page already open in headless Chromium, and a fresh tab
  on the loaded task, each until the page's outliner lists every object (skipped without
  /usr/bin/chromium or with --no-browser);
- per edit operation: the median and 95th percentile over many operations of move, set parameter,
  add, duplicate, delete, undo and redo, through the editor session with the page attached (what a
  click costs the server: the task edit plus the scene and GUI updates it causes; the live checks
  run afterwards on their own thread and are not included).
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
os.environ.setdefault("MUJOCO_GL", "egl")

import tasks  # noqa: E402
from studio.editor.server import EditorServer  # noqa: E402
from studio.editor.session import EditorSession  # noqa: E402
from studio.editor.storage import TaskFolder  # noqa: E402

ITEMS = ("crate", "table", "shelf", "drawer_cabinet", "wall_panel", "self_closing_door", "lift_bar")
CHROMIUM = "/usr/bin/chromium"


def many_objects_task(n: int) -> tasks.Task:
    """`n` items of the library on a 1.2 m grid around the robot, each with its own parameters."""
    editor = tasks.TaskEditor(tasks.templates.make("painting_wall"))
    side = int(n ** 0.5) + 1
    count = len(editor.task.objects)
    i = 0
    while count < n:
        row, col = divmod(i, side)
        i += 1
        x, y = 1.5 + 1.2 * row, -side * 0.6 + 1.2 * col
        asset = ITEMS[i % len(ITEMS)]
        editor.add_object(asset, pose=([x, y, 0.0], [1, 0, 0, 0]))
        count += 1
    return editor.task


def _ms(seconds: float) -> str:
    return f"{seconds * 1000:8.2f} ms"


def time_edits(session: EditorSession, repeats: int) -> dict[str, list[float]]:
    ids = [o["id"] for o in session.task.objects if o["asset"] == "crate"]
    out: dict[str, list[float]] = {k: [] for k in ("move", "set parameter", "add", "duplicate", "delete",
                                                      "undo", "redo")}

    def timed(name, action):
        start = time.perf_counter()
        action()
        out[name].append(time.perf_counter() - start)

    for k in range(repeats):
        oid = ids[k % len(ids)]
        pose = session.task.object(oid)["pose"]["pos"]
        timed("move", lambda: session.move(oid, (pose[0] + 0.05, pose[1], 0.5), snap=True))
        timed("set parameter", lambda: session.set_params(oid, {"mass_kg": 2.0 + (k % 10)}))
        session.select(oid)
        timed("duplicate", session.duplicate_selected)
        timed("delete", session.delete_selected)
        timed("add", lambda: session.add_from_palette("crate"))
        timed("undo", session.undo)
        timed("redo", session.redo)
    return out


def _launch(playwright):
    return playwright.chromium.launch(executable_path=CHROMIUM, args=[
        "--headless", "--no-sandbox", "--disable-gpu", "--disable-background-networking"])


def _outliner_lists(page, n: int, timeout_ms: int = 120_000) -> None:
    page.wait_for_function("n => document.querySelectorAll('button').length >= n", arg=n, timeout=timeout_ms)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--objects", type=int, default=200)
    parser.add_argument("--repeats", type=int, default=30)
    parser.add_argument("--no-browser", action="store_true")
    args = parser.parse_args()
    browser_ok = not args.no_browser and Path(CHROMIUM).exists()

    with tempfile.TemporaryDirectory() as tmp:
        folder = TaskFolder(tmp)
        path = tasks.save(many_objects_task(args.objects), folder.path("many"))
        n = args.objects
        session = EditorSession(folder, None, None, autosave_delay_s=None)
        server = EditorServer(session, port=0).start()  # the editor is running, on an empty task
        print(f"task with {n} objects ({path.stat().st_size / 1024:.0f} KiB)")
        try:
            playwright = page = browser = None
            if browser_ok:
                from playwright.sync_api import sync_playwright

                playwright = sync_playwright().start()
                browser = _launch(playwright)
                page = browser.new_page(viewport={"width": 1100, "height": 760})
                page.goto(server.url)
                page.get_by_role("tab", name="Scene").click(timeout=120_000)
            start = time.perf_counter()
            session.load("many")  # parse, validate, replace the document, update scene and GUI
            loaded = time.perf_counter()
            print(f"load (server, Open in the editor): {_ms(loaded - start)}")
            if page is not None:
                _outliner_lists(page, n)
                print(f"load (browser, same Open):         {_ms(time.perf_counter() - start)}  "
                      "until the open page's outliner lists every object")
                fresh = browser.new_page(viewport={"width": 1100, "height": 760})
                start = time.perf_counter()
                fresh.goto(server.url)
                fresh.get_by_role("tab", name="Scene").click(timeout=120_000)
                _outliner_lists(fresh, n)
                print(f"load (browser, new tab):           {_ms(time.perf_counter() - start)}  "
                      "from opening the page until its outliner lists every object")
                browser.close()
                playwright.stop()
            elif not args.no_browser:
                print("load (browser): skipped (no Chromium at /usr/bin/chromium)")
            print(f"per edit operation with {n} objects (median / p95 of {args.repeats}; server time):")
            for name, samples in time_edits(session, args.repeats).items():
                samples.sort()
                p95 = samples[min(len(samples) - 1, int(0.95 * len(samples)))]
                print(f"  {name:14s} {_ms(statistics.median(samples))} / {_ms(p95)}")
        finally:
            server.stop()


if __name__ == "__main__":
    main()
