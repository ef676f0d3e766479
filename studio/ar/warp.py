"""The curved-screen warp: the second pass that textures the user's view onto the screen's mesh as
the projector sees it.

Once: every projector pixel's ray is cast onto the screen mesh (a MuJoCo depth render of the mesh
from the projector), giving the surface point S it lights. Each frame: the eye's off-axis view gives
the 3×4 matrix taking S to the pixel of the user's view that shows it; one compiled pass writes the
CV_16SC2 fixed-point maps straight from the fixed points (what `cv2.perspectiveTransform` followed by
`cv2.convertMaps` computes, without the float map in between), and one `cv2.remap` fills the
projector image. With a fixed eye the maps are built once and only the remap runs per frame.
"""

from __future__ import annotations

import numpy as np

from studio.ar.projection import OffAxis, pinhole_view
from studio.ar.setup import Projector

from numba import njit

MISS_OFFSET_M = 1e3  # rays that miss the screen point here: far outside every view, so they stay black


def projector_view(projector: Projector, near: float = 0.05, far: float = 20.0) -> OffAxis:
    return pinhole_view(projector.K, projector.world_from_projector, projector.width, projector.height, near, far)


def cast_projector_rays(mesh, projector: Projector) -> tuple[np.ndarray, np.ndarray]:
    """Surface points (H, W, 3) world and a hit mask (H, W) for every projector pixel, by rendering the
    mesh's depth from the projector with MuJoCo."""
    import mujoco

    from studio.ar.render import ViewRenderer

    spec = mujoco.MjSpec()
    spec.add_mesh(name="screen", uservert=np.asarray(mesh.vertices, float).ravel().tolist(),
                  userface=np.asarray(mesh.faces, int).ravel().tolist(), inertia=mujoco.mjtMeshInertia.mjMESH_INERTIA_SHELL)
    spec.worldbody.add_geom(type=mujoco.mjtGeom.mjGEOM_MESH, meshname="screen", contype=0, conaffinity=0)
    T = projector.world_from_projector
    dist = np.linalg.norm(np.asarray(mesh.vertices) - T[:3, 3], axis=1)
    near, far = max(0.01, 0.5 * dist.min()), 2.0 * dist.max()
    model = spec.compile()
    model.stat.extent = 1.0
    model.vis.map.znear, model.vis.map.zfar = near, far
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    with ViewRenderer(model, projector.width, projector.height) as renderer:
        depth = renderer.render(data, projector_view(projector, near, far), mode="depth").astype(float)
    hit = depth < 0.999 * far
    u, v = np.meshgrid(np.arange(projector.width, dtype=float), np.arange(projector.height, dtype=float))
    rays = np.stack([u, v, np.ones_like(u)], axis=-1) @ np.linalg.inv(projector.K).T
    points = (rays * depth[..., None]) @ T[:3, :3].T + T[:3, 3]
    return points, hit


INTER_BITS = 5  # OpenCV's fixed-point maps: 1/32 pixel
INTER_TAB = 1 << INTER_BITS


@njit(cache=True, fastmath=False)
def _fixed_point_maps(points, M, xy, frac):  # pragma: no cover - compiled
    """points (N, 3) float32, M (3, 4) → xy (N, 2) int16, frac (N,) uint16 as cv2.convertMaps(CV_16SC2)."""
    for i in range(points.shape[0]):
        x, y, z = points[i, 0], points[i, 1], points[i, 2]
        w = M[2, 0] * x + M[2, 1] * y + M[2, 2] * z + M[2, 3]
        w = 1.0 / w if w != 0.0 else 0.0
        u = (M[0, 0] * x + M[0, 1] * y + M[0, 2] * z + M[0, 3]) * w * INTER_TAB
        v = (M[1, 0] * x + M[1, 1] * y + M[1, 2] * z + M[1, 3]) * w * INTER_TAB
        u = min(max(u, -2.0e9), 2.0e9)
        v = min(max(v, -2.0e9), 2.0e9)
        iu, iv = int(np.rint(u)), int(np.rint(v))
        xy[i, 0] = min(max(iu >> INTER_BITS, -32768), 32767)
        xy[i, 1] = min(max(iv >> INTER_BITS, -32768), 32767)
        frac[i] = (iv & (INTER_TAB - 1)) * INTER_TAB + (iu & (INTER_TAB - 1))


class CurvedScreenWarp:
    """`warp(view_image, view)` → the projector image (H, W, 3). `view` is the OffAxis the user's image
    was rendered with, `view_size` its (width, height)."""

    def __init__(self, mesh, projector: Projector, view_size: tuple[int, int]):
        import cv2

        self.projector, self.view_size = projector, (int(view_size[0]), int(view_size[1]))
        points, self.hit = cast_projector_rays(mesh, projector)
        if not self.hit.any():
            raise ValueError("ar.projector: the projector does not see the screen (no projector ray meets it)")
        points[~self.hit] = points[self.hit].mean(axis=0) + MISS_OFFSET_M
        rows, cols = np.flatnonzero(self.hit.any(axis=1)), np.flatnonzero(self.hit.any(axis=0))
        # only the projector pixels inside the screen's bounding box get a map; the rest stay black
        self.box = (rows[0], rows[-1] + 1, cols[0], cols[-1] + 1)
        y0, y1, x0, x1 = self.box
        self.points = np.ascontiguousarray(points[y0:y1, x0:x1].reshape(-1, 1, 3), dtype=np.float32)
        self._points_flat = self.points.reshape(-1, 3)
        self._cv2 = cv2
        self._cached: dict[int, tuple[bytes, tuple]] = {}
        self._out: dict[int, np.ndarray] = {}

    def float_map(self, view: OffAxis) -> np.ndarray:
        """(h, w, 2) float32 over `box`: the user-view pixel (cv2.remap convention) each projector pixel
        shows."""
        M = view.pixel_from_world(*self.view_size)
        y0, y1, x0, x1 = self.box
        return self._cv2.perspectiveTransform(self.points, M).reshape(y1 - y0, x1 - x0, 2)

    def maps(self, view: OffAxis, slot: int = 0) -> tuple:
        """CV_16SC2 maps (xy int16 (h, w, 2), interpolation index uint16 (h, w)) for `view`, in the
        buffers of `slot` (one per eye: each keeps its maps while its eye stays put). Rebuilt only
        when the slot's view changes; valid until the slot's next rebuild."""
        key = view.view.tobytes() + view.projection.tobytes()
        cached = self._cached.get(slot)
        if cached is not None and cached[0] == key:
            return cached[1]
        y0, y1, x0, x1 = self.box
        if cached is None:  # buffers allocated once: fresh pages each frame cost more than the maths
            n = self.points.shape[0]
            buffers = (np.empty((n, 2), np.int16), np.empty(n, np.uint16))
        else:
            buffers = (cached[1][0].reshape(-1, 2), cached[1][1].reshape(-1))
        M = np.ascontiguousarray(view.pixel_from_world(*self.view_size), dtype=np.float64)
        _fixed_point_maps(self._points_flat, M, *buffers)
        maps = (buffers[0].reshape(y1 - y0, x1 - x0, 2), buffers[1].reshape(y1 - y0, x1 - x0))
        self._cached[slot] = (key, maps)
        return maps

    def warp(self, view_image: np.ndarray, view: OffAxis, out: np.ndarray | None = None, slot: int = 0) -> np.ndarray:
        """The projector image; `out` (H, W, channels), when given, is reused (its outside stays as is)."""
        map1, map2 = self.maps(view, slot)
        if out is None:
            out = np.zeros((self.projector.height, self.projector.width) + view_image.shape[2:], view_image.dtype)
        y0, y1, x0, x1 = self.box
        box = self._out.get(slot)
        if box is None or box.shape[2:] != view_image.shape[2:] or box.dtype != view_image.dtype:
            box = self._out[slot] = np.empty((y1 - y0, x1 - x0) + view_image.shape[2:], view_image.dtype)
        self._cv2.remap(view_image, map1, map2, self._cv2.INTER_LINEAR, dst=box,
                        borderMode=self._cv2.BORDER_CONSTANT, borderValue=0)
        out[y0:y1, x0:x1] = box
        return out
