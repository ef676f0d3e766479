"""The robot side: the arm's model, force/torque processing, contact rendering, admittance and
impedance control, teleoperation, drivers and safety. Knows nothing of tasks."""

# Force/torque processing, admittance, impedance (TDE) and teleoperation.
from .admittance import ADMITTANCE_PRESETS, Admittance, AdmittanceParams
from .forces import (
    ButterworthLowPass,
    FirstOrderLowPass,
    SensorFault,
    ToolLoad,
    WrenchProcessing,
    WrenchProcessor,
    load_from_mujoco,
)
from .impedance import (
    IMPEDANCE_PRESETS,
    ImpedanceParams,
    PinocchioArm,
    Planar2DOFRobot,
    TDEImpedance,
    planar_2dof_dynamics,
)
from .teleop import (
    DifferentialIK,
    HapticMaster,
    MasterDevice,
    PassivityControl,
    ScriptedHand,
    SlaveCompliance,
    TeleopCommand,
    Teleoperation,
    TeleopScaling,
)

# Contact rendering, passivity, safety, drivers and the loop.
from .contact import (
    Box,
    Capsule,
    ContactMaterial,
    ContactRenderer,
    Coupling,
    Cylinder,
    HingeObject,
    MeshSurface,
    OneDofParams,
    Plane,
    PrismaticObject,
    Sphere,
    SurfaceContact,
    Tool,
    surfaces_from_model,
)
from .drivers import Command, DriverLost, RobotState
from .loop import HapticLoop, LatenessReport, Scheduler
from .passivity import PassivityError, PassivityObserver, passivity_margin
from .safety import LimitSet, SafetyInput, SafetyLimits, SafetyMonitor, exceeded
