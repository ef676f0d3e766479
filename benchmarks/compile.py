"""Compile time of a 50-object task (goal: <= 200 ms), its collision and reachability checks (the
editor's live checks), and the compile time of each template. "warm" compiles reuse the robot
start's IK solutions (cached per process, as the editor's repeated compiles do); "cold" ones solve
the start afresh (the first compile of a layout).

    python benchmarks/compile.py
"""

from __future__ import annotations

import statistics
import time

import tasks
from tasks.collisions import collisions  # noqa: E402
from tasks.compile import compile_task, reachability
from tasks.home import _solve_cached
from tasks.editing import TaskEditor

ASSETS = ("crate", "table", "shelf", "drawer_cabinet", "wall_panel", "lift_bar", "self_closing_door")


def fifty_object_task() -> tasks.Task:
    editor = TaskEditor(tasks.templates.make("painting_wall"))
    k = 0
    while len(editor.task.objects) < 50:
        row, col = divmod(k, 8)
        editor.add_object(ASSETS[k % len(ASSETS)], pose=([2.0 + 1.6 * col, -6.0 + 1.6 * row, 0.0], [1, 0, 0, 0]))
        k += 1
    return editor.task


def timed(func, repeats: int, clock=time.perf_counter) -> list[float]:
    out = []
    for _ in range(repeats):
        start = clock()
        func()
        out.append(clock() - start)
    return out


def cold(func):
    def run():
        _solve_cached.cache_clear()
        func()
    return run


def main() -> None:
    task = fifty_object_task()
    compile_task(task)  # warm-up: imports, JIT of nothing, caches of the schema validator
    times = timed(lambda: compile_task(task), 10)
    cold_times = timed(cold(lambda: compile_task(task)), 5)
    cpu = timed(lambda: compile_task(task), 10, time.thread_time)  # without the time other processes took
    validate = timed(lambda: tasks.validate(task.data), 10)
    scene = compile_task(task)
    print(f"50-object task ({scene.model.nbody} bodies, {scene.model.ngeom} geoms): compile median "
          f"{1000 * statistics.median(times):.1f} ms, min {1000 * min(times):.1f} ms, CPU min {1000 * min(cpu):.1f} ms "
          f"(goal <= 200 ms); "
          f"of which validation {1000 * statistics.median(validate):.1f} ms; cold (start solved afresh) "
          f"median {1000 * statistics.median(cold_times):.1f} ms")
    collide = timed(lambda: collisions(task), 5)
    reach = timed(lambda: reachability(task), 3)
    print(f"50-object task: collision check median {1000 * statistics.median(collide):.1f} ms, "
          f"reachability of its {len(reachability(task))} targets median {1000 * statistics.median(reach):.1f} ms")
    for name in tasks.templates.names():
        template = tasks.templates.make(name)
        times = timed(lambda: compile_task(template), 5)
        cold_times = timed(cold(lambda: compile_task(template)), 3)
        home = compile_task(template).home
        print(f"{name:<15} compile median {1000 * statistics.median(times):.1f} ms warm, "
              f"{1000 * statistics.median(cold_times):.0f} ms cold; start {home.source} ({home.target})")


if __name__ == "__main__":
    main()
