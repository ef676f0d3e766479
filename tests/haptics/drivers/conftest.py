import mujoco
import numpy as np
import pytest

from haptics.robot import add_arm

Q0 = np.array([0.0, 0.5, 0.0, -1.2, 0.0, 0.8, 0.0])
STAND_QUAT = (0.9238795, 0.0, 0.0, 0.3826834)  # 45 deg about z: base frame != world frame
TOOL_MASS = 0.5


def arm_scene():
    """The arm on a rotated, raised stand with a 0.5 kg handle 5 cm out from the flange."""
    spec = mujoco.MjSpec()
    spec.option.timestep = 0.001
    stand = spec.worldbody.add_body(name="stand", pos=[0.1, 0.2, 0.3], quat=list(STAND_QUAT))
    flange = add_arm(spec, stand)
    tool = flange.add_body(name="tool", pos=[0, 0, 0.05])
    tool.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.02, 0, 0], mass=TOOL_MASS, contype=0, conaffinity=0)
    tool.add_site(name="handle")
    return spec.compile()


@pytest.fixture
def scene():
    return arm_scene()


@pytest.fixture
def arm():
    """The scene's constants, for tests (importlib mode cannot import this conftest directly)."""
    from types import SimpleNamespace

    return SimpleNamespace(Q0=Q0, STAND_QUAT=STAND_QUAT, TOOL_MASS=TOOL_MASS, build=arm_scene)
