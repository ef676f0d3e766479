"""Patient sessions: a task joined to the robot on one clock, with virtual humans for simulation.

    session = studio.session.build(task, robot="sim", mode="practice")
    session.run(60.0)
    session.progress()
"""
from .runtime import MODES, ROBOTS, Session, SessionError, admittance_from_task, build, safety_limits

__all__ = ["MODES", "ROBOTS", "Session", "SessionError", "admittance_from_task", "build", "safety_limits"]
