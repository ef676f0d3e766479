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
