"""The robot side: the arm's model, force/torque processing, contact rendering, admittance and
impedance control, teleoperation, drivers and safety. Knows nothing of tasks.

Names load on first use (as in `haptics.robot` and `haptics.drivers`), so that importing a light
module such as `haptics.robot.rotations` does not load pinocchio, MuJoCo or numba.
"""

_LAZY = {
    # force/torque processing, admittance, impedance (TDE) and teleoperation
    "admittance": ("ADMITTANCE_PRESETS", "Admittance", "AdmittanceParams"),
    "forces": ("ButterworthLowPass", "FirstOrderLowPass", "SensorFault", "ToolLoad", "WrenchProcessing",
               "WrenchProcessor", "load_from_mujoco"),
    "impedance": ("IMPEDANCE_PRESETS", "ImpedanceParams", "PinocchioArm", "Planar2DOFRobot", "TDEImpedance",
                  "planar_2dof_dynamics"),
    "teleop": ("DifferentialIK", "HapticMaster", "MasterDevice", "PassivityControl", "ScriptedHand", "SlaveCompliance",
               "TeleopCommand", "Teleoperation", "TeleopScaling"),
    # contact rendering, passivity, safety, drivers and the loop
    "contact": ("Box", "Capsule", "ContactMaterial", "ContactRenderer", "Coupling", "Cylinder", "HingeObject",
                "MeshSurface", "OneDofParams", "Plane", "PrismaticObject", "Sphere", "SurfaceContact", "Tool",
                "surfaces_from_model"),
    "drivers": ("Command", "DriverLost", "RobotState"),
    "loop": ("HapticLoop", "LatenessReport", "Scheduler"),
    "passivity": ("PassivityError", "PassivityObserver", "passivity_margin"),
    "safety": ("LimitSet", "SafetyInput", "SafetyLimits", "SafetyMonitor", "exceeded"),
}
_MODULE_OF = {name: module for module, names in _LAZY.items() for name in names}
__all__ = list(_MODULE_OF)


def __getattr__(name):
    if name in _MODULE_OF:
        import importlib

        value = getattr(importlib.import_module(f".{_MODULE_OF[name]}", __name__), name)
        globals()[name] = value
        return value
    raise AttributeError(f"module {__name__!r} has no attribute {name!r}")


def __dir__():
    return sorted(set(globals()) | set(__all__))
