"""The SIA5-class 7-DOF arm: one description that gives the MuJoCo body tree and pinocchio model.

`SIA5` and `ArmDescription` import nothing heavy; the MuJoCo and pinocchio parts load on first use.
"""
from .description import SIA5, ArmDescription, JointDescription, LinkInertia

_LAZY = {
    "add_arm": "mujoco_model",
    "add_handle": "mujoco_model",
    "build_pinocchio": "kinematics",
    "flange_pose": "kinematics",
    "flange_jacobian": "kinematics",
    "inverse_kinematics": "kinematics",
    "IKResult": "kinematics",
    "ready_posture": "kinematics",
    "FLANGE_FRAME": "kinematics",
    "reachability": "reach",
    "ReachResult": "reach",
}

__all__ = ["SIA5", "ArmDescription", "JointDescription", "LinkInertia", *_LAZY]


def __getattr__(name):
    if name in _LAZY:
        import importlib

        value = getattr(importlib.import_module(f".{_LAZY[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")
