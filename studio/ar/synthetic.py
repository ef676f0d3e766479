"""A simulated projector–camera rig: MuJoCo renders a scene seen by a virtual camera while a virtual
projector lights it with images (e.g. Gray codes). Used by the calibration test and as the embedded
default of `rehab-studio calibrate --simulate`.

Per camera pixel: MuJoCo's depth gives the surface point, MuJoCo's shaded colour its brightness, a
depth render from the projector (a shadow map) whether the projector reaches it; the projector image
is sampled at the point's projector coordinates (bilinear: a lens blurs a pixel into its neighbours).
Rendering at `supersample`× and area-averaging down blurs
edges as a real lens does.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from studio.ar.calibration import depth_to_points
from studio.ar.projection import pinhole_view
from studio.ar.render import ViewRenderer
from studio.ar.setup import Projector

AMBIENT = 0.06
SHADOW_BIAS = 0.02  # a point within 2 % of the shadow map's depth is lit (grazing surfaces)


@dataclass
class PinholeCamera:
    K: np.ndarray
    world_from_camera: np.ndarray  # OpenCV frame
    width: int
    height: int

    def scaled(self, factor: int) -> "PinholeCamera":
        K = self.K.copy()
        K[:2, :2] *= factor
        K[:2, 2] = (K[:2, 2] + 0.5) * factor - 0.5
        return PinholeCamera(K, self.world_from_camera, self.width * factor, self.height * factor)


def look_at(eye, target, up=(0, 0, 1)) -> np.ndarray:
    """World-from-camera (OpenCV frame: z towards `target`, y down)."""
    eye, target = np.asarray(eye, float), np.asarray(target, float)
    z = target - eye
    z /= np.linalg.norm(z)
    x = np.cross(z, up)
    x /= np.linalg.norm(x)
    T = np.eye(4)
    T[:3, :3] = np.c_[x, np.cross(z, x), z]
    T[:3, 3] = eye
    return T


def _render(model, data, cam: PinholeCamera, mode: str) -> np.ndarray:
    extent = model.stat.extent
    view = pinhole_view(cam.K, cam.world_from_camera, cam.width, cam.height,
                        model.vis.map.znear * extent, model.vis.map.zfar * extent)
    with ViewRenderer(model, cam.width, cam.height) as r:
        return r.render(data, view, mode=mode)


def _world_points(depth: np.ndarray, cam: PinholeCamera) -> np.ndarray:
    T = cam.world_from_camera
    return depth_to_points(depth.astype(float), cam.K) @ T[:3, :3].T + T[:3, 3]


class StructuredLightRig:
    """`capture(image)` → what the camera sees while the projector shows `image` (H, W uint8)."""

    def __init__(self, model, data, camera: PinholeCamera, projector: Projector, supersample: int = 2,
                 noise: float = 1.0, seed: int = 0):
        self.camera, self.projector, self.supersample, self.noise = camera, projector, supersample, noise
        self._rng = np.random.default_rng(seed)
        fine = camera.scaled(supersample)
        far = model.vis.map.zfar * model.stat.extent
        depth = _render(model, data, fine, "depth")
        shade = _render(model, data, fine, "rgb").astype(np.float32).mean(axis=2) / 255.0
        points = _world_points(depth, fine)
        uv, z = self._project(points)
        pc = PinholeCamera(projector.K, projector.world_from_projector, projector.width, projector.height)
        shadow = _render(model, data, pc, "depth").astype(float)
        iu, iv = np.floor(uv[..., 0] + 0.5).astype(int), np.floor(uv[..., 1] + 0.5).astype(int)
        inside = (iu >= 0) & (iu < projector.width) & (iv >= 0) & (iv < projector.height) & (depth < 0.999 * far)
        ciu, civ = np.clip(iu, 0, projector.width - 1), np.clip(iv, 0, projector.height - 1)
        self._lit = inside & (z <= shadow[civ, ciu] * (1 + SHADOW_BIAS) + 2e-3)
        # bilinear taps in float (cv2.remap rounds its weights to 1/32 px, which moves stripe edges)
        u = np.clip(np.nan_to_num(uv[..., 0]), 0, projector.width - 1.001)
        v = np.clip(np.nan_to_num(uv[..., 1]), 0, projector.height - 1.001)
        u0, v0 = np.floor(u).astype(np.intp), np.floor(v).astype(np.intp)
        fu, fv = (u - u0).astype(np.float32), (v - v0).astype(np.float32)
        lit = self._lit.astype(np.float32)
        self._taps = [(v0, u0, (1 - fu) * (1 - fv) * lit), (v0, u0 + 1, fu * (1 - fv) * lit),
                      (v0 + 1, u0, (1 - fu) * fv * lit), (v0 + 1, u0 + 1, fu * fv * lit)]
        self._shade = shade
        # ground truth at the camera's own pixel centres
        self.depth = _render(model, data, camera, "depth").astype(float)
        self.points_camera = depth_to_points(self.depth, camera.K)
        self.truth_xy, truth_z = self._project(_world_points(self.depth, camera))
        ti = np.floor(self.truth_xy + 0.5).astype(int)
        inside = ((ti[..., 0] >= 0) & (ti[..., 0] < projector.width) & (ti[..., 1] >= 0) & (ti[..., 1] < projector.height)
                  & (self.depth < 0.999 * far))
        tc = (np.clip(ti[..., 1], 0, projector.height - 1), np.clip(ti[..., 0], 0, projector.width - 1))
        self.truth_lit = inside & (truth_z <= shadow[tc] * (1 + SHADOW_BIAS) + 2e-3)

    def _project(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        T = np.linalg.inv(self.projector.world_from_projector)
        cam = points @ T[:3, :3].T + T[:3, 3]
        uvw = cam @ self.projector.K.T
        with np.errstate(divide="ignore", invalid="ignore"):
            return uvw[..., :2] / uvw[..., 2:3], cam[..., 2]

    def capture(self, image: np.ndarray) -> np.ndarray:
        import cv2

        # the projector's lens spreads each pixel over its neighbours: bilinear between pixel centres
        image = np.asarray(image, np.float32) / 255.0
        light = sum(image[r, c] * w for r, c, w in self._taps)
        fine = 255.0 * self._shade * (AMBIENT + (1 - AMBIENT) * light)
        out = cv2.resize(fine, (self.camera.width, self.camera.height), interpolation=cv2.INTER_AREA)
        out += self._rng.normal(0, self.noise, out.shape)
        return np.clip(np.rint(out), 0, 255).astype(np.uint8)


def calibration_scene():
    """A known non-planar scene: a floor, two boxes, a sphere and a tilted panel (all matte grey)."""
    import mujoco

    spec = mujoco.MjSpec()
    spec.visual.headlight.ambient = [0.5, 0.5, 0.5]
    spec.visual.headlight.diffuse = [0.5, 0.5, 0.5]
    grey = [0.8, 0.8, 0.8, 1]
    wb = spec.worldbody
    wb.add_geom(type=mujoco.mjtGeom.mjGEOM_PLANE, size=[2, 2, 0.1], rgba=grey)
    wb.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.15, 0.12, 0.15], pos=[-0.2, 0.1, 0.15], rgba=grey)
    wb.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.1, 0.2, 0.07], pos=[0.25, -0.15, 0.07],
                quat=[0.9659, 0, 0, 0.2588], rgba=grey)
    wb.add_geom(type=mujoco.mjtGeom.mjGEOM_SPHERE, size=[0.12, 0, 0], pos=[0.2, 0.25, 0.12], rgba=grey)
    wb.add_geom(type=mujoco.mjtGeom.mjGEOM_BOX, size=[0.2, 0.01, 0.15], pos=[0.0, -0.42, 0.2],
                quat=[0.9239, 0.3827, 0, 0], rgba=grey)
    model = spec.compile()
    model.stat.extent = 1.0
    model.vis.map.znear, model.vis.map.zfar = 0.2, 6.0
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    return model, data


def calibration_rig(projector_size=(256, 160), camera_size=(800, 600), **kw) -> StructuredLightRig:
    """The scene of `calibration_scene` lit by a projector 1.4 m above it with a shifted principal point,
    seen by a camera from the side."""
    model, data = calibration_scene()
    pw, ph = projector_size
    K_p = np.array([[1.05 * pw, 0, 0.52 * pw], [0, 1.05 * pw, 0.62 * ph], [0, 0, 1]])
    projector = Projector(pw, ph, K_p, look_at([0.15, -0.3, 1.4], [0.0, 0.0, 0.0]))
    cw, ch = camera_size
    K_c = np.array([[0.9 * cw, 0, (cw - 1) / 2], [0, 0.9 * cw, (ch - 1) / 2], [0, 0, 1]])
    camera = PinholeCamera(K_c, look_at([-0.5, -0.9, 1.1], [0.0, 0.0, 0.1]), cw, ch)
    return StructuredLightRig(model, data, camera, projector, **kw)
