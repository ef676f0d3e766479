"""Build the arm's MuJoCo body tree with the MjSpec API from an `ArmDescription`."""
from __future__ import annotations

import math

import mujoco
import numpy as np

from .description import SIA5, ArmDescription, JointDescription

_ARM_RGBA = (0.85, 0.86, 0.88, 1.0)
_JOINT_RGBA = (0.15, 0.35, 0.75, 1.0)
# Arm geoms collide with the world's default geoms (contype 1) but not with each other: the
# capsules of non-adjacent links overlap near joints by construction.
_ARM_CONTYPE, _ARM_CONAFFINITY = 2, 1


def add_arm(
    spec: mujoco.MjSpec,
    parent: mujoco.MjsBody,
    arm: ArmDescription = SIA5,
    prefix: str = "robot/",
    kp: float | np.ndarray | None = None,
    kv: float | np.ndarray | None = None,
) -> mujoco.MjsBody:
    """Add the arm under `parent` and return its flange body.

    Creates bodies `{prefix}base`, `{prefix}<joint>_link`, `{prefix}flange`; hinge joints and position
    actuators named `{prefix}<joint>` (ctrlrange = joint range, stiffness `kp` and damping `kv` per
    joint, scalars or (nq,), default the description's); sites `{prefix}flange` and `{prefix}ft_site`; sensors
    `{prefix}ft_force` and `{prefix}ft_torque`.

    The flange body's frame is the flange: origin on the flange face, +z the approach direction.
    It carries no mass and is welded to the last link, so the F/T sensors on it report exactly the
    interaction between the wrist and whatever is built on the flange body (the tool's load),
    expressed in the sensor-site frame. MuJoCo's convention: the force/torque the wrist exerts ON
    the tool side (a hanging tool of mass m reads +m g upwards); `haptics.forces` converts it.
    """
    gains = _per_joint(kp, [j.position_kp for j in arm.joints], "kp", arm.nq)
    dampings = _per_joint(kv, [j.position_kv for j in arm.joints], "kv", arm.nq)
    angle_scale = 180.0 / math.pi if spec.compiler.degree else 1.0  # the spec's angle unit
    base = parent.add_body(name=f"{prefix}base")
    base.add_geom(
        name=f"{prefix}base_geom", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        fromto=[0, 0, 0, 0, 0, arm.base_height_m - arm.joints[0].link_radius_m],
        size=[arm.base_radius_m, 0, 0], rgba=_ARM_RGBA, density=0, contype=_ARM_CONTYPE, conaffinity=_ARM_CONAFFINITY,
    )
    body = base
    for i, (joint, gain, damping, lower, upper) in enumerate(zip(arm.joints, gains, dampings, arm.lower, arm.upper)):
        face = arm.flange_origin_m if i == arm.nq - 1 else None
        body = _add_link(spec, body, joint, prefix, (gain, damping), lower, upper, angle_scale, face)
    flange = body.add_body(name=f"{prefix}flange", pos=list(arm.flange_origin_m), quat=list(arm.flange_quat_wxyz))
    flange.add_site(name=f"{prefix}flange", size=[0.005, 0, 0], rgba=[1, 0, 0, 1])
    flange.add_site(name=f"{prefix}ft_site", size=[0.004, 0, 0], rgba=[0, 1, 0, 1])
    for kind, suffix in ((mujoco.mjtSensor.mjSENS_FORCE, "force"), (mujoco.mjtSensor.mjSENS_TORQUE, "torque")):
        spec.add_sensor(name=f"{prefix}ft_{suffix}", type=kind, objtype=mujoco.mjtObj.mjOBJ_SITE,
                        objname=f"{prefix}ft_site")
    return flange


def add_handle(flange: mujoco.MjsBody, offset_m, mass_kg: float, name: str = "handle",
               radius_m: float = 0.02) -> mujoco.MjsBody:
    """A handle on the flange: a body `name` at `offset_m` (flange frame) with a sphere of `mass_kg`
    that touches nothing (contype 0) and a site `name` where a patient's wrench is applied."""
    handle = flange.add_body(name=name, pos=[float(c) for c in offset_m])
    handle.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[radius_m, 0, 0], mass=float(mass_kg), contype=0,
                    conaffinity=0)
    handle.add_site(name=name)
    return handle


def _add_link(spec, parent, joint: JointDescription, prefix, gains, lower, upper, angle_scale, face=None):
    body = parent.add_body(name=f"{prefix}{joint.name}_link", pos=list(joint.origin_m))
    body.explicitinertial = True
    body.mass = joint.link.mass_kg
    body.ipos = list(joint.link.com_m)
    body.inertia = list(joint.link.inertia_diag_kg_m2)
    body.add_joint(
        name=f"{prefix}{joint.name}", type=mujoco.mjtJoint.mjJNT_HINGE, axis=list(joint.axis),
        range=[lower * angle_scale, upper * angle_scale], limited=mujoco.mjtLimited.mjLIMITED_TRUE,
        armature=joint.armature_kg_m2, damping=joint.damping_nm_s_per_rad,
    )
    _add_link_geoms(body, joint, prefix, face)
    actuator = spec.add_actuator(
        name=f"{prefix}{joint.name}", target=f"{prefix}{joint.name}", trntype=mujoco.mjtTrn.mjTRN_JOINT,
        ctrlrange=[lower, upper], ctrllimited=mujoco.mjtLimited.mjLIMITED_TRUE,
        forcerange=[-joint.torque_limit_nm, joint.torque_limit_nm], forcelimited=mujoco.mjtLimited.mjLIMITED_TRUE,
    )
    actuator.set_to_position(kp=float(gains[0]), kv=float(gains[1]))
    return body


def _add_link_geoms(body, joint: JointDescription, prefix: str, face=None) -> None:
    """A short joint housing along the axis and a capsule along the link; geoms carry no mass
    (the body's explicit inertia is the one shared with pinocchio). The last joint's housing ends
    flush with the flange face (`face`) so nothing of the arm sticks out past the flange."""
    r = joint.link_radius_m
    axis = np.asarray(joint.axis, dtype=float) * r
    start, end = -axis, axis
    if face is not None:
        end = np.asarray(face, dtype=float)
        start = end - 2 * r * end / np.linalg.norm(end)
    body.add_geom(
        name=f"{prefix}{joint.name}_housing", type=mujoco.mjtGeom.mjGEOM_CYLINDER,
        fromto=[*start, *end], size=[r * 1.05, 0, 0], rgba=_JOINT_RGBA, density=0,
        contype=_ARM_CONTYPE, conaffinity=_ARM_CONAFFINITY,
    )
    if joint.link_end_m is not None and np.linalg.norm(joint.link_end_m) > 1e-9:
        body.add_geom(
            name=f"{prefix}{joint.name}_capsule", type=mujoco.mjtGeom.mjGEOM_CAPSULE,
            fromto=[0, 0, 0, *joint.link_end_m], size=[r * 0.9, 0, 0], rgba=_ARM_RGBA, density=0,
            contype=_ARM_CONTYPE, conaffinity=_ARM_CONAFFINITY,
        )


def _per_joint(value, default, field: str, n: int) -> np.ndarray:
    if value is None:
        return np.asarray(default, dtype=float)
    arr = np.broadcast_to(np.asarray(value, dtype=float), (n,)) if np.ndim(value) == 0 else np.asarray(value, float)
    if arr.shape != (n,) or not np.all(np.isfinite(arr)) or np.any(arr <= 0):
        raise ValueError(f"{field}: must be a positive number or {n} positive numbers")
    return arr
