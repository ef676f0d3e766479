"""The haptic loop tests' arm: the SIA5 in MuJoCo with a 0.3 kg handle on its flange, held at Q0."""
import mujoco
import numpy as np

from haptics.drivers.sim import SimDriver
from haptics.robot import add_arm, add_handle

Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
HANDLE = (0.0, 0.0, 0.05)


def arm_with_handle():
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    flange = add_arm(spec, spec.worldbody)
    add_handle(flange, HANDLE, 0.3)
    driver = SimDriver(spec.compile(), handle_site="handle")
    driver.set_joint_positions(Q0)
    return driver
