"""MuJoCo names and ids of a compiled task scene, resolved once at compile time (`CompiledScene.ids`
and `CompiledScene.goals`), so a run, a tracker or a driver indexes arrays and never looks a name up.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from types import MappingProxyType
from typing import Mapping

import numpy as np

from tasks.frames import ROBOT_PREFIX


_NONE = np.zeros(0, dtype=int)


@dataclass
class GoalTargets:
    """MuJoCo names a goal is scored on (`to_json()`), and their ids in the compiled model
    (`bind`: `*_ids`, `joint_qpos` qpos addresses; -1 or empty when absent)."""

    object_body: str | None = None
    geoms: list[str] = field(default_factory=list)
    sites: list[str] = field(default_factory=list)
    joints: list[str] = field(default_factory=list)
    attach: str | None = None  # an inactive connect equality: the tool's working point to the held site
    held_site: str | None = None  # the object's site the robot holds for this goal
    sensors: list[str] = field(default_factory=list)  # sensors the goal type added for its tracker
    object_body_id: int = field(default=-1, repr=False)
    geom_ids: np.ndarray = field(default_factory=lambda: _NONE, repr=False)
    site_ids: np.ndarray = field(default_factory=lambda: _NONE, repr=False)
    joint_ids: np.ndarray = field(default_factory=lambda: _NONE, repr=False)
    joint_qpos: np.ndarray = field(default_factory=lambda: _NONE, repr=False)
    attach_id: int = field(default=-1, repr=False)
    held_site_id: int = field(default=-1, repr=False)
    sensor_adrs: np.ndarray = field(default_factory=lambda: _NONE, repr=False)  # their `sensordata` addresses

    NAMES = ("object_body", "geoms", "sites", "joints", "attach", "held_site", "sensors")

    def to_json(self) -> dict:
        return {k: getattr(self, k) for k in self.NAMES}

    def bind(self, model) -> None:
        """Resolve the names in `model` (called once by the compiler)."""
        self.object_body_id = model.body(self.object_body).id if self.object_body else -1
        self.geom_ids = np.array([model.geom(g).id for g in self.geoms], dtype=int)
        self.site_ids = np.array([model.site(s).id for s in self.sites], dtype=int)
        self.joint_ids = np.array([model.joint(j).id for j in self.joints], dtype=int)
        self.joint_qpos = np.array([model.jnt_qposadr[j] for j in self.joint_ids], dtype=int)
        self.attach_id = model.equality(self.attach).id if self.attach else -1
        self.held_site_id = model.site(self.held_site).id if self.held_site else -1
        self.sensor_adrs = np.array([model.sensor_adr[model.sensor(n).id] for n in self.sensors], dtype=int)


@dataclass(frozen=True, eq=False)
class SceneIds:
    """Ids in the compiled model. The arm's arrays follow `SIA5.joint_names` (S, L, E, U, R, B, T);
    sites and sensors are -1 (and the arrays empty) in a scene without the robot.

    arm_joints, arm_qpos, arm_dof, arm_actuators: joint ids, qpos and dof addresses, actuator ids;
    flange_site, ft_site, tcp_site: the flange, the F/T sensor's site, the tool's working point;
    ft_force_adr, ft_torque_adr: `sensordata` addresses of the F/T sensor's force and torque (3 each);
    mount_body: the arm's mount (root of every arm and tool body); tool_geoms: the tool's geoms;
    bodies: object id -> its body id."""

    arm_joints: np.ndarray
    arm_qpos: np.ndarray
    arm_dof: np.ndarray
    arm_actuators: np.ndarray
    flange_site: int
    ft_site: int
    tcp_site: int
    ft_force_adr: int
    ft_torque_adr: int
    mount_body: int
    tool_geoms: np.ndarray
    bodies: Mapping[str, int]


def resolve_ids(model, rt, goals: dict[str, GoalTargets], tool_geoms: list[str], robot: bool) -> SceneIds:
    """Every id a run needs, from the names the compiler gave (see `SceneIds`)."""
    from haptics.robot import SIA5

    for targets in goals.values():
        targets.bind(model)
    bodies = MappingProxyType({oid: model.body(oid).id for oid in rt.objects})
    empty = np.zeros(0, dtype=int)
    if not robot:
        return SceneIds(empty, empty, empty, empty, -1, -1, -1, -1, -1, -1, empty, bodies)
    joints = np.array([model.joint(f"{ROBOT_PREFIX}{n}").id for n in SIA5.joint_names], dtype=int)
    tcp = rt.tool_site
    tcp_site = model.site(tcp).id if tcp is not None and tool_geoms else -1
    return SceneIds(
        arm_joints=joints, arm_qpos=model.jnt_qposadr[joints].astype(int), arm_dof=model.jnt_dofadr[joints].astype(int),
        arm_actuators=np.array([model.actuator(f"{ROBOT_PREFIX}{n}").id for n in SIA5.joint_names], dtype=int),
        flange_site=model.site(f"{ROBOT_PREFIX}flange").id, ft_site=model.site(f"{ROBOT_PREFIX}ft_site").id,
        tcp_site=tcp_site,
        ft_force_adr=int(model.sensor_adr[model.sensor(f"{ROBOT_PREFIX}ft_force").id]),
        ft_torque_adr=int(model.sensor_adr[model.sensor(f"{ROBOT_PREFIX}ft_torque").id]),
        mount_body=model.body(f"{ROBOT_PREFIX}mount").id,
        tool_geoms=np.array([model.geom(g).id for g in tool_geoms], dtype=int), bodies=bodies)
