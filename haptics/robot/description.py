"""The one description of the SIA5-class 7-DOF arm that both MuJoCo and pinocchio models are built from.

Kinematics (joint origins, axes, limits) are public facts about the Yaskawa Motoman SIA5 class of arm.
Masses, inertias, armature, damping, torque limits and gains are OUR ESTIMATES, chosen to be
plausible for a 30 kg, 5 kg-payload arm; they are labelled ``estimate`` below and are not
manufacturer data.

Frames: every joint frame has the base orientation at q = 0 (only translations between joints), so at
q = 0 the upper arm points up (+z) and the forearm along +x. The flange frame has its origin on the
flange face and +z along the approach direction (out of the flange, base +x at q = 0).
"""
from __future__ import annotations

from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

Vec3 = tuple[float, float, float]


def _cylinder_inertia(mass: float, radius: float, length: float, axis: int) -> Vec3:
    """Diagonal inertia (kg m^2) of a solid cylinder about its centre, long axis = `axis` (0, 1, 2)."""
    axial = 0.5 * mass * radius**2
    transverse = mass * (3 * radius**2 + length**2) / 12.0
    diag = [transverse, transverse, transverse]
    diag[axis] = axial
    return (diag[0], diag[1], diag[2])


@dataclass(frozen=True)
class LinkInertia:
    """Mass properties of the link moved by one joint, in that joint's frame. Estimates."""

    mass_kg: float
    com_m: Vec3
    inertia_diag_kg_m2: Vec3


@dataclass(frozen=True)
class JointDescription:
    """One revolute joint and the link it moves.

    origin_m: position of this joint in the previous joint's frame (base frame for the first joint).
    axis: unit rotation axis in this joint's frame (equal to the base axes at q = 0).
    link_end_m: where the visual/collision capsule of the link ends (start is the joint origin);
    None for a link whose capsule runs along the joint axis only.
    """

    name: str
    origin_m: Vec3
    axis: Vec3
    lower_deg: float
    upper_deg: float
    velocity_limit_deg_s: float  # approximate published class figure
    torque_limit_nm: float  # estimate
    link: LinkInertia  # estimate
    link_radius_m: float
    link_end_m: Vec3 | None
    armature_kg_m2: float = 0.05  # estimate: reflected rotor inertia
    damping_nm_s_per_rad: float = 2.0  # estimate: viscous joint friction
    position_kp: float = 2000.0  # default servo stiffness of the simulated position actuator
    position_kv: float = 50.0  # its damping, about critical for the estimated inertia at the joint


@dataclass(frozen=True)
class ArmDescription:
    """An immutable serial-arm description: joints from base to wrist, then the flange."""

    name: str
    joints: tuple[JointDescription, ...]
    flange_origin_m: Vec3  # in the last joint's frame
    flange_quat_wxyz: tuple[float, float, float, float]  # flange frame in the last joint's frame
    base_height_m: float  # visual pedestal from the mounting plane to the first joint
    base_radius_m: float
    payload_kg: float
    notes: str = field(default="")
    # A natural working posture (deg) that IK prefers among its solutions (`ready_posture`): joint S
    # faces the work, the upper arm leans a little forward, the forearm and wrist are straight.
    ready_deg: tuple[float, ...] = (0.0, 15.0, 0.0, 15.0, 0.0, 0.0, 0.0)

    @cached_property
    def joint_names(self) -> tuple[str, ...]:
        return tuple(j.name for j in self.joints)

    @property
    def nq(self) -> int:
        return len(self.joints)

    @cached_property
    def lower(self) -> np.ndarray:
        """Lower joint limits (rad), shape (nq,)."""
        return _readonly(np.deg2rad([j.lower_deg for j in self.joints]))

    @cached_property
    def upper(self) -> np.ndarray:
        """Upper joint limits (rad), shape (nq,)."""
        return _readonly(np.deg2rad([j.upper_deg for j in self.joints]))

    @cached_property
    def velocity_limits(self) -> np.ndarray:
        """Joint speed limits (rad/s), shape (nq,)."""
        return _readonly(np.deg2rad([j.velocity_limit_deg_s for j in self.joints]))

    @cached_property
    def torque_limits(self) -> np.ndarray:
        """Joint torque limits (N m), shape (nq,). Estimates."""
        return _readonly(np.array([j.torque_limit_nm for j in self.joints], dtype=float))

    @cached_property
    def shoulder_m(self) -> np.ndarray:
        """The shoulder point (where the first two joint axes meet) in the base frame."""
        return _readonly(np.asarray(self.joints[0].origin_m, dtype=float) + self.joints[1].origin_m)

    @cached_property
    def max_reach_m(self) -> float:
        """A guaranteed upper bound of the flange's distance from the shoulder.

        The chain shoulder -> joints E.. -> flange is cut into segments whose length no joint can
        change (every joint strictly inside a segment has its axis through the segment's start);
        by the triangle inequality the reach is at most the sum of those lengths."""
        points, axes = [np.zeros(3)], [np.zeros(3)]
        for joint in self.joints[2:]:
            points.append(points[-1] + joint.origin_m)
            axes.append(np.asarray(joint.axis, dtype=float))
        points.append(points[-1] + self.flange_origin_m)
        total, start = 0.0, 0
        for end in range(1, len(points)):
            if end + 1 < len(points) and _on_axis(points[start], points[end], axes[end]):
                continue
            total += float(np.linalg.norm(points[end] - points[start]))
            start = end
        return total

    def clip(self, q: np.ndarray) -> np.ndarray:
        """q clamped into the joint limits."""
        return np.clip(q, self.lower, self.upper)


def _on_axis(point: np.ndarray, axis_point: np.ndarray, axis: np.ndarray) -> bool:
    """True when `point` lies on the line through `axis_point` along `axis`."""
    return bool(np.linalg.norm(np.cross(point - axis_point, axis)) < 1e-12)


def _readonly(a: np.ndarray) -> np.ndarray:
    a = np.asarray(a, dtype=float)
    a.flags.writeable = False
    return a


def _link(mass: float, start: Vec3, end: Vec3, radius: float, extra_mass: float = 0.0) -> LinkInertia:
    """Estimated link inertia: a solid cylinder between start and end (mostly axis-aligned)."""
    s, e = np.asarray(start, float), np.asarray(end, float)
    d = e - s
    length = float(np.linalg.norm(d))
    axis = int(np.argmax(np.abs(d))) if length > 0 else 2
    com = tuple(float(x) for x in (s + e) / 2)
    return LinkInertia(mass + extra_mass, com, _cylinder_inertia(mass + extra_mass, radius, max(length, 2 * radius), axis))


# Published SIA5-class kinematics (issue 2, section 5); mass properties are estimates (~29 kg moving).
SIA5 = ArmDescription(
    name="SIA5-class 7-DOF arm (our model)",
    joints=(
        JointDescription("S", (0.0, 0.0, 0.31), (0, 0, 1), -180, 180, 200, 300,
                         _link(6.0, (0, 0, -0.08), (0, 0, 0.08), 0.075), 0.075, None,
                         armature_kg_m2=0.5, damping_nm_s_per_rad=8.0, position_kp=4000.0, position_kv=150.0),
        JointDescription("L", (0.0, 0.0, 0.0), (0, 1, 0), -110, 110, 200, 300,
                         _link(5.0, (0, 0, 0), (0, 0, 0.27), 0.065), 0.065, (0.0, 0.0, 0.27),
                         armature_kg_m2=0.5, damping_nm_s_per_rad=8.0, position_kp=4000.0, position_kv=150.0),
        JointDescription("E", (0.0, 0.0, 0.27), (0, 0, 1), -170, 170, 220, 150,
                         _link(4.0, (0, 0, -0.05), (0.085, 0, 0), 0.06), 0.06, (0.085, 0.0, 0.0),
                         armature_kg_m2=0.25, damping_nm_s_per_rad=5.0, position_kp=2500.0, position_kv=70.0),
        JointDescription("U", (0.085, 0.0, 0.0), (0, -1, 0), -90, 115, 200, 150,
                         _link(3.5, (0, 0, 0), (0.27, 0, 0.06), 0.055), 0.055, (0.27, 0.0, 0.06),
                         armature_kg_m2=0.25, damping_nm_s_per_rad=5.0, position_kp=2500.0, position_kv=60.0),
        JointDescription("R", (0.27, 0.0, 0.06), (-1, 0, 0), -90, 90, 350, 40,
                         _link(2.5, (-0.08, 0, 0), (0, 0, 0), 0.05), 0.05, None,
                         armature_kg_m2=0.05, damping_nm_s_per_rad=2.0, position_kp=800.0, position_kv=14.0),
        JointDescription("B", (0.0, 0.0, 0.0), (0, -1, 0), -110, 110, 350, 40,
                         _link(1.5, (0, 0, 0), (0.134, 0, 0), 0.045), 0.045, (0.134, 0.0, 0.0),
                         armature_kg_m2=0.05, damping_nm_s_per_rad=2.0, position_kp=800.0, position_kv=14.0),
        # T link includes the F/T sensor body (ATI Gamma class, ~0.25 kg estimate) on the robot side.
        JointDescription("T", (0.134, 0.0, 0.0), (-1, 0, 0), -90, 90, 350, 20,
                         _link(0.5, (0, 0, 0), (0.011, 0, 0), 0.04, extra_mass=0.25), 0.04, (0.011, 0.0, 0.0),
                         armature_kg_m2=0.02, damping_nm_s_per_rad=1.0, position_kp=400.0, position_kv=6.0),
    ),
    flange_origin_m=(0.011, 0.0, 0.0),
    # Rotation of +90 deg about y: flange +z = T frame +x (the approach direction).
    flange_quat_wxyz=(float(np.sqrt(0.5)), 0.0, float(np.sqrt(0.5)), 0.0),
    base_height_m=0.31,
    base_radius_m=0.09,
    payload_kg=5.0,
    notes="Kinematics from public facts; masses, inertias, armature, damping, torque limits are estimates.",
)
