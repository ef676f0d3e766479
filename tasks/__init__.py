"""Task documents: the versioned JSON, its validation, templates, goals and scoring, and the
compiler from a task to a MuJoCo scene (`mujoco.MjSpec`).

    import tasks
    task = tasks.load("painting.json")       # parse + migrate + validate -> tasks.Task
    task = tasks.templates.make("drawer")
    tasks.save(task, "drawer.json")          # stable layout, atomic write
    tasks.validate(data)                     # raises tasks.TaskValidationError(.errors=[(path, rule)])
    editor = tasks.TaskEditor(task)          # undoable editing (see tasks.editing)
    scene = tasks.compile_task(task)         # -> CompiledScene (MjSpec, MjModel, MJCF text, names, ids)

The typed model (read these, not `task.data[...]`):

    task.spec                                # tasks.model.TaskSpec (frozen dataclasses), once per version
    task.spec.robot.base.pos, task.spec.objects[0].params, task.spec.goals[0].min_fraction
    task.resolved                            # tasks.resolved.ResolvedTask: .objects[id].params/.affordances/
                                             #   .world, .tool, .base, .held_affordance(id), .support_frames
    scene.spec, scene.resolved, scene.ids    # what a scene was compiled from; MuJoCo ids (tasks.scene_ids)
    tasks.goals.goal_type("paint_coverage")  # the goal-type registry: schema, needs, tracker, describe, form
"""

from tasks.document import MIGRATIONS, Task, copy_json, diff, dumps, load, loads, migration, new_task_data, save
from tasks.schema import SCHEMA_ID, VERSION, task_schema
from tasks.validation import TaskValidationError, validate, validation_errors

__all__ = ["MIGRATIONS", "SCHEMA_ID", "VERSION", "Task", "TaskEditor", "TaskValidationError", "collisions",
           "compile_task", "copy_json", "diff", "dumps", "load", "loads", "migration", "new_task_data",
           "reachability", "save", "task_schema", "templates", "validate", "validation_errors"]


def __getattr__(name):
    # heavier parts load on first use, so `import tasks` stays cheap for the CLI
    if name == "TaskEditor":
        from tasks.editing import TaskEditor
        return TaskEditor
    if name == "templates":
        import tasks.templates as templates
        return templates
    if name in ("compile_task", "reachability", "collisions", "CompiledScene"):
        import tasks.compile as compile_module
        return getattr(compile_module, name)
    raise AttributeError(f"module 'tasks' has no attribute {name!r}")
