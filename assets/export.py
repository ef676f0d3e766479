"""Writing an item's geometry to a file (GLB keeps the parts and colours; STL is one solid)."""

from __future__ import annotations

from pathlib import Path
from typing import Any, Mapping

import trimesh

from assets.base import Asset

FORMATS = (".glb", ".stl", ".obj", ".ply")


def scene(asset: Asset, params: Mapping[str, Any] | None = None) -> trimesh.Scene:
    """The item's named parts as a trimesh scene, in the item frame."""
    resolved = asset.resolve(params)
    out = trimesh.Scene()
    for name, mesh in asset.meshes(resolved).items():
        out.add_geometry(mesh, node_name=name, geom_name=name)
    return out


def export(asset: Asset, params: Mapping[str, Any] | None, path: str | Path) -> Path:
    """Write the item to `path`; the suffix chooses the format (.glb, .stl, .obj or .ply)."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in FORMATS:
        raise ValueError(f"{path}: unsupported export format {suffix or '(none)'!r} (use {', '.join(FORMATS)})")
    parts = scene(asset, params)
    if suffix == ".glb":
        data = parts.export(file_type="glb")
    else:
        data = solid(parts).export(file_type=suffix[1:])
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def solid(parts: trimesh.Scene) -> trimesh.Trimesh:
    """All parts as one watertight solid: the boolean union (manifold3d), so touching parts do not
    leave shared faces behind that would break the watertightness of single-solid formats."""
    meshes = list(parts.geometry.values())
    if len(meshes) == 1:
        return meshes[0]
    return trimesh.boolean.union(meshes, engine="manifold")
