"""Headless MuJoCo runs of a compiled task (the old home of the runner, its trackers, the arm and
the virtual patients, which now live by job):

- `tasks.runner`: `frames`, `simulate`, `Frame`, `SimulationSummary`;
- `tasks.goals`: one module per goal type with its live tracker (e.g. `PaintTracker`);
- `tasks.arm`: IK and joint paths of the arm; `tasks.patients`: the scripted virtual patients.

    for frame in tasks.simulate.frames(scene, seconds=10, mode="scripted", every=25):
        show(frame.time, frame.scores["paint"].details["coverage"])       # the editor's preview
    summary = tasks.simulate.simulate(scene, seconds=2)                    # -> SimulationSummary
"""

from tasks.arm import Arm, JointMove, JointPath
from tasks.goals import GoalState, make_trackers
from tasks.goals.paint_coverage import PaintTracker
from tasks.patients import (BarPatientScript, GaitModel, HoldAndMoveScript, IdleScript, PaintScript,
                            make_script)
from tasks.runner import MODES, Frame, SimulationSummary, frames, simulate

__all__ = ["MODES", "Arm", "BarPatientScript", "Frame", "GaitModel", "GoalState", "HoldAndMoveScript", "IdleScript",
           "JointMove", "JointPath", "PaintScript", "PaintTracker", "SimulationSummary", "frames", "make_script",
           "make_trackers", "simulate"]
