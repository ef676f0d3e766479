"""Rendering a MuJoCo scene through an off-axis view (offscreen, EGL/OSMesa)."""

from __future__ import annotations

import numpy as np

from studio.ar.projection import OffAxis, apply_to_mujoco

HIDDEN_GROUP = 5


def ensure_offscreen_size(model, width: int, height: int) -> None:
    """Grow the model's offscreen buffer to hold a `width` × `height` render."""
    model.vis.global_.offwidth = max(int(model.vis.global_.offwidth), int(width))
    model.vis.global_.offheight = max(int(model.vis.global_.offheight), int(height))


class ViewRenderer:
    """`render(data, view)` → (height, width, 3) uint8 RGB (row 0 at the top); `mode="depth"` gives
    metres along the view axis, `mode="segmentation"` (height, width, 2) object id and type. The view replaces MuJoCo's camera frustum (both stereo slots,
    so mono rendering does not average two eyes). The clip planes are the model's (`vis.map.znear`,
`zfar` × `stat.extent`), the ones MuJoCo's depth read-back assumes."""

    def __init__(self, model, width: int, height: int, hidden_prefixes: tuple[str, ...] = ()):
        """`hidden_prefixes`: geoms whose names start with one of these are not drawn (the real
        things a projection must not paint over: the robot arm, the floor), on a copy of the model."""
        import copy

        import mujoco

        if hidden_prefixes:
            model = copy.copy(model)
            for i in range(model.ngeom):
                if model.geom(i).name.startswith(tuple(hidden_prefixes)):
                    model.geom_group[i] = HIDDEN_GROUP
        ensure_offscreen_size(model, width, height)
        self.model, self.width, self.height = model, int(width), int(height)
        self._renderer = mujoco.Renderer(model, self.height, self.width)
        self._option = mujoco.MjvOption()
        self._option.geomgroup[HIDDEN_GROUP] = 0

    def render(self, data, view: OffAxis, mode: str = "rgb") -> np.ndarray:
        r = self._renderer
        r.disable_depth_rendering()
        r.disable_segmentation_rendering()
        if mode == "depth":
            r.enable_depth_rendering()
        elif mode == "segmentation":
            r.enable_segmentation_rendering()
        elif mode != "rgb":
            raise ValueError(f"mode: must be rgb, depth or segmentation, got {mode!r}")
        r.update_scene(data, camera=-1, scene_option=self._option)
        extent = self.model.stat.extent
        near, far = self.model.vis.map.znear * extent, self.model.vis.map.zfar * extent
        for cam in r.scene.camera:
            apply_to_mujoco(cam, view, near, far)
        return r.render()

    def close(self) -> None:
        self._renderer.close()

    def __enter__(self):
        return self

    def __exit__(self, *exc):
        self.close()
