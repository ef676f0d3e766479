"""Showing a compiled MuJoCo model in viser: each visible geom (`tasks.scene_meshes`) in its body's frame,
bodies as scene frames whose poses are copied from `MjData` (`xpos`, `xquat`, wxyz like viser).

Used for the robot at its base pose in the editor and for the MuJoCo preview run, so what the
therapist sees is exactly what the simulator simulates.
"""

from __future__ import annotations

import mujoco

from tasks.scene_meshes import geom_meshes


class ModelView:
    """A compiled model shown under `root` in a viser scene: one frame per body, its geoms inside.
    `update(data)` moves the body frames (one atomic batch); only bodies with geoms are sent."""

    def __init__(self, scene, root: str, model: mujoco.MjModel, body_ids=None, visible: bool = True):
        self.scene, self.root = scene, root.rstrip("/")
        self.frames: dict[int, object] = {}
        for geom in geom_meshes(model, body_ids):
            if geom.body_id not in self.frames:
                self.frames[geom.body_id] = scene.add_frame(
                    f"{self.root}/b{geom.body_id}", show_axes=False, visible=visible)
            rgb = tuple(int(round(255 * c)) for c in geom.rgba[:3])
            scene.add_mesh_simple(
                f"{self.root}/b{geom.body_id}/{geom.name}", geom.mesh.vertices, geom.mesh.faces,
                color=rgb, opacity=geom.rgba[3] if geom.rgba[3] < 1.0 else None,
                flat_shading=False)

    def update(self, data: mujoco.MjData) -> None:
        for body_id, frame in self.frames.items():
            frame.position = tuple(float(v) for v in data.xpos[body_id])
            frame.wxyz = tuple(float(v) for v in data.xquat[body_id])

    def set_visible(self, visible: bool) -> None:
        for frame in self.frames.values():
            frame.visible = visible

    def remove(self) -> None:
        for frame in self.frames.values():
            frame.remove()
        self.frames.clear()
