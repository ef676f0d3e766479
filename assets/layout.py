"""One description of an item's parts from which both its trimesh geometry and its MuJoCo bodies are
made, so the two never disagree.

An item returns a tree of `Link`s (rigid bodies) from `layout(params)`. Each link holds primitive
`Part`s (box, cylinder, capsule, sphere, or a trimesh mesh), optional `JointSpec`s that connect it to
its parent, and a total mass spread over its parts in proportion to their volume. `LayoutAsset`
turns that tree into `meshes(params)` (every part placed in the item frame at the joints' zero
position) and `build(...)` (MuJoCo geoms, joints, child bodies, and one site per affordance).

Sizes here are full extents (box: x, y, z; cylinder/capsule: radius, length along the part's z),
not MuJoCo's half sizes; the conversion happens once, in `_add_geom`.
"""

from __future__ import annotations

import abc
import math
from dataclasses import dataclass, field
from typing import Any, Literal, Mapping

import numpy as np
import trimesh
import trimesh.transformations as _TT  # wxyz quaternions, like the rest of the studio

from assets.base import Affordance, Asset

Shape = Literal["box", "cylinder", "capsule", "sphere", "mesh"]
Vec3 = tuple[float, float, float]
Quat = tuple[float, float, float, float]

IDENTITY: Quat = (1.0, 0.0, 0.0, 0.0)
# Quaternions (wxyz) that turn a part's z axis onto the named item axis (for cylinders and capsules).
ALONG_X: Quat = (math.sqrt(0.5), 0.0, math.sqrt(0.5), 0.0)
ALONG_Y: Quat = (math.sqrt(0.5), -math.sqrt(0.5), 0.0, 0.0)
ALONG_Z: Quat = IDENTITY



def frame_quat(x_axis, z_axis) -> Quat:
    """wxyz quaternion of the frame whose x and z axes point along the given item-frame directions."""
    x = np.asarray(x_axis, float) / np.linalg.norm(x_axis)
    z = np.asarray(z_axis, float) / np.linalg.norm(z_axis)
    y = np.cross(z, x)
    matrix = np.eye(4)
    matrix[:3, :3] = np.column_stack([x, y, z])
    return tuple(float(v) for v in trimesh.transformations.quaternion_from_matrix(matrix))


# Face frames (x along the face's width, y up the face, z the outward normal) and approach frames
# (z along the hand's or tool's approach, into the item).
FACE_OUT_X: Quat = frame_quat((0, 1, 0), (1, 0, 0))
FACE_UP: Quat = IDENTITY
APPROACH_FROM_FRONT: Quat = frame_quat((0, -1, 0), (-1, 0, 0))
APPROACH_FROM_ABOVE: Quat = frame_quat((0, 1, 0), (0, 0, -1))

# A small palette so the library looks like one family in the editor and the thumbnails.
WOOD = (0.72, 0.53, 0.34, 1.0)
DARK_WOOD = (0.50, 0.35, 0.22, 1.0)
STEEL = (0.62, 0.64, 0.68, 1.0)
DARK_STEEL = (0.30, 0.31, 0.34, 1.0)
WHITE = (0.92, 0.92, 0.90, 1.0)
PAINT = (0.25, 0.55, 0.85, 1.0)
RUBBER = (0.12, 0.12, 0.13, 1.0)
FOAM = (0.95, 0.80, 0.35, 1.0)
PLASTIC_RED = (0.80, 0.22, 0.18, 1.0)
PLASTIC_GREEN = (0.25, 0.65, 0.35, 1.0)
HANDLE = (0.20, 0.20, 0.22, 1.0)


@dataclass(frozen=True)
class Part:
    """A solid piece of a link, posed in the link frame. `contact=False` makes it visual only."""

    name: str
    shape: Shape
    size: tuple[float, ...]
    pos: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = IDENTITY
    rgba: tuple[float, float, float, float] = STEEL
    contact: bool = True
    friction: float | None = None  # sliding friction coefficient; MuJoCo's default when None
    mass_kg: float | None = None  # a fixed share of the link's mass; the rest is spread by volume
    surface_velocity: Vec3 | None = None  # a moving surface, e.g. a treadmill belt (m/s, link frame)
    shown: bool = True  # False: a collision-only shape, left out of `meshes` and hidden in MuJoCo (group 3)
    mesh: trimesh.Trimesh | None = field(default=None, compare=False)  # for shape "mesh"

    def trimesh(self) -> trimesh.Trimesh:
        """This part as a watertight trimesh (for primitives) in the link frame, coloured."""
        if self.shape == "box":
            m = trimesh.creation.box(extents=self.size)
        elif self.shape == "cylinder":
            m = trimesh.creation.cylinder(radius=self.size[0], height=self.size[1], sections=32)
        elif self.shape == "capsule":
            m = trimesh.creation.capsule(radius=self.size[0], height=self.size[1], count=(16, 16))
        elif self.shape == "sphere":
            m = trimesh.creation.icosphere(subdivisions=2, radius=self.size[0])
        else:
            m = self.mesh.copy()
        m.apply_transform(_TT.translation_matrix(self.pos) @ _TT.quaternion_matrix(self.quat))
        m.visual.face_colors = np.round(np.asarray(self.rgba) * 255).astype(np.uint8)
        return m

    def volume(self) -> float:
        if self.shape == "box":
            return float(np.prod(self.size))
        if self.shape == "cylinder":
            return math.pi * self.size[0] ** 2 * self.size[1]
        if self.shape == "capsule":
            r, h = self.size[0], self.size[1]
            return math.pi * r * r * h + 4.0 / 3.0 * math.pi * r ** 3
        if self.shape == "sphere":
            return 4.0 / 3.0 * math.pi * self.size[0] ** 3
        return abs(float(self.mesh.volume))


@dataclass(frozen=True)
class JointSpec:
    """A joint connecting a link to its parent. Slide range in m, hinge range in rad; the spring
    pulls towards `springref` with `stiffness` (N/m or N m/rad)."""

    name: str
    type: Literal["slide", "hinge"]
    axis: Vec3
    range: tuple[float, float]
    pos: Vec3 = (0.0, 0.0, 0.0)
    stiffness: float = 0.0
    springref: float = 0.0
    damping: float = 0.0
    frictionloss: float = 0.0
    armature: float = 0.0
    limited: bool = True

    def describe(self) -> dict[str, Any]:
        unit = "m" if self.type == "slide" else "rad"
        return {"type": self.type, "axis": list(self.axis), "range": list(self.range), "range_unit": unit,
                "stiffness": self.stiffness, "springref": self.springref, "damping": self.damping,
                "frictionloss": self.frictionloss}


@dataclass(frozen=True)
class Link:
    """A rigid body of the item. The root link is the body `build` is given; children become child
    bodies named `{prefix}{name}` at `pos`/`quat` in the parent frame."""

    name: str
    parts: tuple[Part, ...]
    mass_kg: float
    pos: Vec3 = (0.0, 0.0, 0.0)
    quat: Quat = IDENTITY
    joints: tuple[JointSpec, ...] = ()
    children: tuple["Link", ...] = ()

    def walk(self, parent_pose: np.ndarray | None = None):
        """Yield (link, pose of the link in the item frame) depth first."""
        base = np.eye(4) if parent_pose is None else parent_pose
        pose = base @ _TT.translation_matrix(self.pos) @ _TT.quaternion_matrix(self.quat)
        yield self, pose
        for child in self.children:
            yield from child.walk(pose)


def matrix_pose(matrix: np.ndarray) -> tuple[Vec3, Quat]:
    pos = tuple(float(v) for v in matrix[:3, 3])
    quat = trimesh.transformations.quaternion_from_matrix(matrix)
    return pos, tuple(float(v) for v in quat)


def site_name(prefix: str, affordance: Affordance) -> str:
    """The MuJoCo site `build` adds for an affordance: `{prefix}{kind}/{name}` (e.g. `crate1/grasp/left`).
    Joint and spring affordances have no site (their joint is named in `affordance.joint`)."""
    return f"{prefix}{affordance.kind}/{affordance.name}"


SITE_KINDS = ("grasp", "paintable", "contact", "support", "stance", "mount")


class LayoutAsset(Asset):
    """An item described by `layout(params)`; `meshes` and `build` are derived from it.

    Affordances of the kinds in `SITE_KINDS` become sites; `data["link"]` names the link they move
    with (the root when absent), their pose stays in the item frame at the joints' zero position.
    Subclasses may extend `build_extra` (tendons, for instance)."""

    def resolve(self, overrides: Mapping[str, Any] | None = None) -> dict[str, Any]:
        values = super().resolve(overrides)
        self.check_together(values)
        return values

    def check_together(self, params: Mapping[str, Any]) -> None:
        """Rules that tie parameters together; raise `ParamError` naming the parameter (default: none)."""

    @abc.abstractmethod
    def layout(self, params: Mapping[str, Any]) -> Link:
        """The item's links, parts and joints for these parameters (every concrete item defines it)."""

    def meshes(self, params: Mapping[str, Any]) -> dict[str, trimesh.Trimesh]:
        out: dict[str, trimesh.Trimesh] = {}
        for link, pose in self.layout(params).walk():
            for part in link.parts:
                if not part.shown:
                    continue
                mesh = part.trimesh()
                mesh.apply_transform(pose)
                out[part.name] = mesh
        return out

    def build(self, spec, body, params: Mapping[str, Any], prefix: str) -> None:
        root = self.layout(params)
        bodies = {root.name: body}
        poses = {}
        _build_link(spec, body, root, prefix, bodies, is_root=True)
        for link, pose in root.walk():
            poses[link.name] = pose
        for aff in self.affordances(params):
            if aff.kind not in SITE_KINDS:
                continue
            link_name = aff.data.get("link", root.name)
            local = np.linalg.inv(poses[link_name]) @ _TT.translation_matrix(aff.pos) @ _TT.quaternion_matrix(aff.quat)
            pos, quat = matrix_pose(local)
            bodies[link_name].add_site(name=site_name(prefix, aff), pos=pos, quat=quat,
                                       size=[0.01, 0.01, 0.01], rgba=[1.0, 0.5, 0.0, 0.5], group=3)
        self.build_extra(spec, bodies, params, prefix)

    def build_extra(self, spec, bodies: dict, params: Mapping[str, Any], prefix: str) -> None:
        """Hook for elements that are not geoms, joints or sites (default: nothing more)."""


def _build_link(spec, body, link: Link, prefix: str, bodies: dict, is_root: bool = False) -> None:
    import mujoco

    # MuJoCo 4 joint stiffness and damping are polynomial coefficients; the first is the linear term.
    if not is_root:
        body = body.add_body(name=f"{prefix}{link.name}", pos=list(link.pos), quat=list(link.quat))
        bodies[link.name] = body
    # hinge angles are radians here; MjSpec reads them in the spec's compiler unit (degrees by default)
    angle = math.degrees(1.0) if spec.compiler.degree else 1.0
    for joint in link.joints:
        hinge = joint.type == "hinge"
        kind = mujoco.mjtJoint.mjJNT_HINGE if hinge else mujoco.mjtJoint.mjJNT_SLIDE
        scale = angle if hinge else 1.0
        body.add_joint(name=f"{prefix}{joint.name}", type=kind, axis=list(joint.axis), pos=list(joint.pos),
                       range=[joint.range[0] * scale, joint.range[1] * scale],
                       limited=mujoco.mjtLimited.mjLIMITED_TRUE if joint.limited else mujoco.mjtLimited.mjLIMITED_FALSE,
                       stiffness=[joint.stiffness, 0.0, 0.0], springref=joint.springref * scale,
                       damping=[joint.damping, 0.0, 0.0],
                       frictionloss=joint.frictionloss, armature=joint.armature)
    for part, mass in zip(link.parts, part_masses(link)):
        _add_geom(spec, body, part, prefix, mass)
    for child in link.children:
        _build_link(spec, body, child, prefix, bodies)


def part_masses(link: Link) -> list[float]:
    """Each part's mass: its fixed share if it has one, else the rest of the link's mass by volume."""
    fixed = sum(p.mass_kg for p in link.parts if p.mass_kg is not None)
    free_volume = sum(p.volume() for p in link.parts if p.mass_kg is None) or 1.0
    rest = max(link.mass_kg - fixed, 0.0)
    return [p.mass_kg if p.mass_kg is not None else rest * p.volume() / free_volume for p in link.parts]


def _add_geom(spec, body, part: Part, prefix: str, mass_kg: float) -> None:
    import mujoco

    name = f"{prefix}{part.name}"
    kwargs: dict[str, Any] = dict(name=name, pos=list(part.pos), quat=list(part.quat), rgba=list(part.rgba),
                                  mass=mass_kg)
    if part.shape == "box":
        kwargs.update(type=mujoco.mjtGeom.mjGEOM_BOX, size=[s / 2 for s in part.size])
    elif part.shape in ("cylinder", "capsule"):
        kind = mujoco.mjtGeom.mjGEOM_CYLINDER if part.shape == "cylinder" else mujoco.mjtGeom.mjGEOM_CAPSULE
        kwargs.update(type=kind, size=[part.size[0], part.size[1] / 2, 0.0])
    elif part.shape == "sphere":
        kwargs.update(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[part.size[0], 0.0, 0.0])
    else:
        mesh_name = f"{name}_mesh"
        asset = spec.add_mesh(name=mesh_name, uservert=part.mesh.vertices.ravel().tolist(),
                              userface=part.mesh.faces.ravel().tolist())
        if not part.mesh.is_watertight:  # an open surface has no volume; MuJoCo weighs it as a shell
            asset.inertia = mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL
        kwargs.update(type=mujoco.mjtGeom.mjGEOM_MESH, meshname=mesh_name)
    if not part.contact:
        kwargs.update(contype=0, conaffinity=0, group=1)
    if not part.shown:
        kwargs.update(group=3)
    if part.surface_velocity is not None:
        kwargs.update(surfacevel=[*part.surface_velocity, 0.0, 0.0, 0.0])  # linear, angular
    if part.friction is not None:
        kwargs.update(friction=[part.friction, 0.005, 0.0001])
    body.add_geom(**kwargs)
