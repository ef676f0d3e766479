"""Thumbnails for the editor: each item rendered offscreen by MuJoCo from a scene built with the item's
own `build`, cached in memory and on disk in the user's cache directory (never in the repository)."""

from __future__ import annotations

import hashlib
import json
import math
import os
from pathlib import Path
from typing import Any, Mapping

import numpy as np

from assets.base import Asset

RENDER_VERSION = 1  # bump when the look of the thumbnails changes, so old cache entries are ignored
_MEMORY: dict[str, bytes] = {}


def cache_dir() -> Path:
    """`$REHAB_STUDIO_CACHE/thumbnails`, else the XDG cache (`~/.cache/rehab-studio/thumbnails`)."""
    root = os.environ.get("REHAB_STUDIO_CACHE")
    if root:
        return Path(root) / "thumbnails"
    xdg = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(xdg) / "rehab-studio" / "thumbnails"


def cache_key(asset: Asset, params: Mapping[str, Any], size: int) -> str:
    content = {"id": asset.id, "params": dict(params), "size": size, "version": RENDER_VERSION,
               "content": getattr(asset, "content_hash", "")}  # an imported mesh's own bytes
    return hashlib.sha256(json.dumps(content, sort_keys=True).encode()).hexdigest()[:24]


def thumbnail(asset: Asset, size: int = 128, params: Mapping[str, Any] | None = None) -> bytes:
    """PNG bytes of the item (with `params` over its defaults), `size` x `size` pixels."""
    if not isinstance(size, int) or not 16 <= size <= 1024:
        raise ValueError(f"size: must be a whole number between 16 and 1024 (got {size!r})")
    resolved = asset.resolve(params)
    key = cache_key(asset, resolved, size)
    if key in _MEMORY:
        return _MEMORY[key]
    path = cache_dir() / f"{asset.id}-{key}.png"
    try:
        png = path.read_bytes()
    except OSError:
        png = encode_png(render(asset, resolved, size))
        _store(path, png)
    _MEMORY[key] = png
    return png


def render(asset: Asset, params: Mapping[str, Any], size: int) -> np.ndarray:
    """An RGB image (size, size, 3) uint8 of the item seen from the front-left, above."""
    import mujoco

    model = _scene(asset, params)
    data = mujoco.MjData(model)
    mujoco.mj_forward(model, data)
    centre, radius = _bounding_sphere(model, data)
    camera = mujoco.MjvCamera()
    camera.lookat[:] = centre
    camera.azimuth, camera.elevation = 215.0, -22.0
    camera.distance = 1.05 * radius / math.sin(math.radians(model.vis.global_.fovy / 2))
    with mujoco.Renderer(model, size, size) as renderer:
        renderer.update_scene(data, camera=camera)
        return renderer.render().copy()


def _scene(asset: Asset, params: Mapping[str, Any]):
    import mujoco

    spec = mujoco.MjSpec()
    spec.visual.global_.offwidth = spec.visual.global_.offheight = 1024
    spec.visual.headlight.ambient = [0.35, 0.35, 0.35]
    spec.visual.headlight.diffuse = [0.45, 0.45, 0.45]
    spec.add_texture(name="sky", type=mujoco.mjtTexture.mjTEXTURE_SKYBOX, builtin=mujoco.mjtBuiltin.mjBUILTIN_GRADIENT,
                     rgb1=[0.93, 0.95, 0.98], rgb2=[0.70, 0.74, 0.80], width=64, height=64)
    spec.worldbody.add_light(name="key", pos=[2.0, -2.0, 4.0], dir=[-0.4, 0.4, -0.8], diffuse=[0.6, 0.6, 0.6])
    body = spec.worldbody.add_body(name="item")
    asset.build(spec, body, params, "thumb/")
    return spec.compile()


def _bounding_sphere(model, data) -> tuple[np.ndarray, float]:
    """Centre and radius of the sphere around the axis-aligned box of every geom."""
    lo, hi = np.full(3, np.inf), np.full(3, -np.inf)
    for g in range(model.ngeom):
        rot = data.geom_xmat[g].reshape(3, 3)
        centre = data.geom_xpos[g] + rot @ model.geom_aabb[g][:3]
        half = np.abs(rot) @ model.geom_aabb[g][3:]
        lo, hi = np.minimum(lo, centre - half), np.maximum(hi, centre + half)
    return (lo + hi) / 2, max(float(np.linalg.norm(hi - lo) / 2), 1e-3)


def encode_png(rgb: np.ndarray) -> bytes:
    import cv2

    ok, buffer = cv2.imencode(".png", np.ascontiguousarray(rgb[..., ::-1]))
    if not ok:
        raise RuntimeError("OpenCV could not encode the thumbnail as PNG")
    return buffer.tobytes()


def _store(path: Path, png: bytes) -> None:
    """Write atomically; a cache that cannot be written is only a slower cache."""
    try:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_bytes(png)
        os.replace(tmp, path)
    except OSError:
        pass
