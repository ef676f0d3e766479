"""Import of a user's own mesh (STL, OBJ, PLY, GLB) as a library item.

Every check names the file and the problem and raises `MeshImportError` (a `ValueError`): wrong
suffix, missing, empty or oversized file, unreadable or truncated content, no triangles, too many
triangles, NaN or infinite coordinates, an absurd size for the unit scale, no volume. A mesh that
is not watertight imports for looks and collision (its convex hull) but gets no mass from its
volume: give `mass_kg`.
"""

from __future__ import annotations

import hashlib
import io
import math
import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Mapping

import numpy as np
import trimesh

from assets.base import Affordance, Category, ParamSpec, CATEGORIES
from assets.layout import FACE_UP, STEEL, Link, LayoutAsset, Part

SUFFIXES = (".stl", ".obj", ".ply", ".glb")
DEFAULT_MAX_BYTES = 50 * 1024 * 1024
DEFAULT_MAX_FACES = 200_000
SANE_EXTENT_M = (0.005, 5.0)  # smallest and largest overall size that make sense for a therapy item
DEFAULT_DENSITY_KG_PER_M3 = 700.0  # wood-like; a light plastic part is about 1000-1200
MIN_VOLUME_FRACTION = 1e-4  # of the bounding box: less is a flat or degenerate shape


class MeshImportError(ValueError):
    """A user's mesh file was refused; the message names the file and the problem."""

    def __init__(self, path: Path | str, problem: str):
        super().__init__(f"{path}: {problem}")
        self.path, self.problem = str(path), problem


@dataclass(frozen=True)
class MeshReport:
    """What the import found and did, for the editor to show."""

    path: str
    file_type: str
    file_bytes: int
    vertices: int
    faces: int
    unit_scale: float
    extents_m: tuple[float, float, float]
    watertight: bool
    volume_m3: float | None  # None when not watertight: the volume is not defined
    mass_kg: float
    mass_source: str  # "density" (volume x density) or "given"
    hull_vertices: int
    notes: tuple[str, ...] = ()

    def to_json(self) -> dict[str, Any]:
        return {k: (list(v) if isinstance(v, tuple) else v) for k, v in self.__dict__.items()}


@dataclass
class _Loaded:
    mesh: trimesh.Trimesh
    hull: trimesh.Trimesh
    notes: list[str] = field(default_factory=list)


def import_mesh(path: str | Path, *, unit_scale: float = 1.0, max_bytes: int = DEFAULT_MAX_BYTES,
                max_faces: int = DEFAULT_MAX_FACES, density_kg_per_m3: float = DEFAULT_DENSITY_KG_PER_M3,
                mass_kg: float | None = None, asset_id: str | None = None, display_name: str | None = None,
                category: Category = "ADL") -> "CustomMeshAsset":
    """Read, check and prepare a user's mesh. `unit_scale` converts the file's units to metres (a file
    in millimetres: 0.001). The item's origin is put under the mesh's centre on its lowest point."""
    path = Path(path)
    _check_options(path, unit_scale, max_bytes, max_faces, density_kg_per_m3, mass_kg, category)
    raw = _read_bounded(path, max_bytes)
    loaded = _load(path, raw, unit_scale, max_faces)
    mesh = loaded.mesh
    watertight = bool(mesh.is_watertight and mesh.is_winding_consistent and mesh.volume > 0)
    if mass_kg is None:
        if not watertight:
            raise MeshImportError(path, f"is not watertight ({_open_edges(mesh)} open edges), so it has no volume "
                                        "to compute a mass from: give mass_kg, or repair the mesh")
        mass_kg, source = density_kg_per_m3 * float(mesh.volume), "density"
        if mass_kg < 0.001:
            raise MeshImportError(path, f"weighs {mass_kg * 1000:.3g} g at {density_kg_per_m3:g} kg/m3: "
                                        "too light to simulate (check unit_scale or give mass_kg)")
    else:
        source = "given"
    report = MeshReport(str(path), path.suffix.lower()[1:], len(raw), len(mesh.vertices), len(mesh.faces),
                        unit_scale, tuple(float(e) for e in mesh.extents), watertight,
                        float(mesh.volume) if watertight else None, float(mass_kg), source,
                        len(loaded.hull.vertices), tuple(loaded.notes))
    ident = asset_id or "custom_" + (re.sub(r"[^a-z0-9]+", "_", path.stem.lower()).strip("_") or "mesh")
    return CustomMeshAsset(ident, display_name or path.stem, category, mesh, loaded.hull, report,
                           content_hash=hashlib.sha256(raw).hexdigest()[:16] + f"@{unit_scale:g}")


def _check_options(path, unit_scale, max_bytes, max_faces, density, mass_kg, category) -> None:
    if path.suffix.lower() not in SUFFIXES:
        raise MeshImportError(path, f"unsupported file type {repr(path.suffix) if path.suffix else '(no suffix)'} "
                                    f"(use {', '.join(SUFFIXES)})")
    for name, value in (("unit_scale", unit_scale), ("density_kg_per_m3", density)):
        if isinstance(value, bool) or not isinstance(value, (int, float)) or not math.isfinite(value) or value <= 0:
            raise MeshImportError(path, f"{name}: must be a finite number > 0 (got {value!r})")
    if mass_kg is not None and (not isinstance(mass_kg, (int, float)) or not math.isfinite(mass_kg)
                                or not 0.001 <= mass_kg <= 200):
        raise MeshImportError(path, f"mass_kg: must be between 0.001 and 200 (got {mass_kg!r})")
    if category not in CATEGORIES:
        raise MeshImportError(path, f"category: must be one of {', '.join(CATEGORIES)}")
    del max_bytes, max_faces  # checked where they apply


def _read_bounded(path: Path, max_bytes: int) -> bytes:
    try:
        size = path.stat().st_size
        if not path.is_file():
            raise MeshImportError(path, "is not a regular file")
    except FileNotFoundError:
        raise MeshImportError(path, "no such file") from None
    except OSError as exc:
        raise MeshImportError(path, f"cannot be read ({exc.strerror or exc})") from None
    if size == 0:
        raise MeshImportError(path, "is empty")
    if size > max_bytes:
        raise MeshImportError(path, f"is {_mb(size)}, over the import limit of {_mb(max_bytes)}")
    with path.open("rb") as handle:
        raw = handle.read(max_bytes + 1)
    if len(raw) > max_bytes:  # grew while we looked
        raise MeshImportError(path, f"is over the import limit of {_mb(max_bytes)}")
    return raw


def _load(path: Path, raw: bytes, unit_scale: float, max_faces: int) -> _Loaded:
    kind = path.suffix.lower()[1:]
    _check_structure(path, kind, raw, max_faces)
    try:
        with np.errstate(all="ignore"):
            loaded = trimesh.load(io.BytesIO(raw), file_type=kind, force="mesh", process=False)
    except Exception as exc:  # noqa: BLE001 - every parser failure is a bad file, named as such
        raise MeshImportError(path, f"cannot be read as {kind.upper()} ({type(exc).__name__}: "
                                    f"{_short(exc)})") from None
    if not isinstance(loaded, trimesh.Trimesh) or len(loaded.faces) == 0:
        raise MeshImportError(path, f"contains no triangles (not a valid {kind.upper()} mesh?)")
    if len(loaded.faces) > max_faces:
        raise MeshImportError(path, f"has {len(loaded.faces)} triangles, over the limit of {max_faces} "
                                    "(simplify it first)")
    vertices = np.asarray(loaded.vertices, dtype=float)
    if not np.isfinite(vertices).all():
        bad = int((~np.isfinite(vertices)).any(axis=1).sum())
        raise MeshImportError(path, f"has {bad} {'vertex' if bad == 1 else 'vertices'} with NaN or infinite "
                                    "coordinates")
    if len(loaded.faces) and (loaded.faces.max() >= len(vertices) or loaded.faces.min() < 0):
        raise MeshImportError(path, "has faces that refer to vertices it does not have")
    mesh = trimesh.Trimesh(vertices * unit_scale, loaded.faces, process=True, validate=True)
    notes = []
    if len(mesh.faces) < len(loaded.faces):
        notes.append(f"dropped {len(loaded.faces) - len(mesh.faces)} degenerate or duplicate triangles")
    if len(mesh.faces) == 0:
        raise MeshImportError(path, "has only degenerate triangles (no area)")
    _check_size(path, mesh, unit_scale)
    if mesh.is_watertight and mesh.volume < 0:
        mesh.invert()
        notes.append("faces pointed inwards; turned them outwards")
    hull = _hull(path, mesh)
    lo, hi = mesh.bounds
    offset = np.array([-(lo[0] + hi[0]) / 2, -(lo[1] + hi[1]) / 2, -lo[2]])
    mesh.apply_translation(offset)
    hull.apply_translation(offset)
    if np.abs(offset).max() > 1e-9:
        notes.append(f"moved by {np.round(offset, 4).tolist()} m so the origin is under the centre, on the bottom")
    return _Loaded(mesh, hull, notes)


def _check_structure(path: Path, kind: str, raw: bytes, max_faces: int) -> None:
    """Cheap checks before parsing: a binary STL's triangle count must match its length, and
    no parser is handed a declared face count above the limit."""
    if kind == "stl" and not raw[:5].lower().startswith(b"solid"):
        if len(raw) < 84:
            raise MeshImportError(path, f"is truncated: {len(raw)} bytes, a binary STL needs at least 84")
        count = int.from_bytes(raw[80:84], "little")
        expected = 84 + 50 * count
        if len(raw) < expected:
            raise MeshImportError(path, f"is truncated or not an STL: it declares {count} triangles, which need "
                                        f"{expected} bytes, but has {len(raw)}")
        if count > max_faces:
            raise MeshImportError(path, f"declares {count} triangles, over the limit of {max_faces}")
    if kind == "glb" and raw[:4] != b"glTF":
        raise MeshImportError(path, "is not a GLB file (it does not start with 'glTF')")
    if kind == "ply":
        if not raw.startswith(b"ply"):
            raise MeshImportError(path, "is not a PLY file (it does not start with 'ply')")
        match = re.search(rb"element\s+face\s+(\d+)", raw[:4096])
        if match and int(match.group(1)) > max_faces:
            raise MeshImportError(path, f"declares {int(match.group(1))} triangles, over the limit of {max_faces}")


def _check_size(path: Path, mesh: trimesh.Trimesh, unit_scale: float) -> None:
    size = float(mesh.extents.max())
    lo, hi = SANE_EXTENT_M
    if size > hi:
        hint = " (is it in millimetres? try unit_scale=0.001)" if size / 1000 <= hi else ""
        raise MeshImportError(path, f"is {size:.4g} m across with unit_scale={unit_scale:g}: too large for a "
                                    f"therapy item (at most {hi:g} m){hint}")
    if size < lo:
        hint = " (is it in metres with unit_scale=0.001? try unit_scale=1)" if unit_scale < 1 else ""
        raise MeshImportError(path, f"is {size * 1000:.3g} mm across with unit_scale={unit_scale:g}: too small "
                                    f"for a therapy item (at least {lo * 1000:g} mm){hint}")


def _hull(path: Path, mesh: trimesh.Trimesh) -> trimesh.Trimesh:
    box = float(np.prod(np.maximum(mesh.extents, 1e-12)))
    try:
        hull = mesh.convex_hull
    except Exception:  # noqa: BLE001 - qhull refuses flat point sets
        hull = None
    if hull is None or len(hull.faces) < 4 or hull.volume < MIN_VOLUME_FRACTION * box or min(mesh.extents) <= 0:
        raise MeshImportError(path, "has no volume: its points are flat or collinear (extents "
                                    f"{np.round(mesh.extents, 4).tolist()} m)")
    return hull


def _open_edges(mesh: trimesh.Trimesh) -> int:
    edges = mesh.edges_sorted
    _, counts = np.unique(edges, axis=0, return_counts=True)
    return int((counts == 1).sum())


def _mb(n: int) -> str:
    return f"{n / 1024 / 1024:.3g} MB" if n >= 1024 * 1024 else f"{n} bytes"


def _short(exc: BaseException) -> str:
    text = " ".join(str(exc).split()) or "no detail"
    return text[:160]


class CustomMeshAsset(LayoutAsset):
    """A user's mesh as a library item: the mesh for looks, its convex hull for collision, the mass
    from its volume (watertight) or as given. Register it with `assets.register` to use it by id."""

    def __init__(self, asset_id: str, display_name: str, category: Category, mesh: trimesh.Trimesh,
                 hull: trimesh.Trimesh, report: MeshReport, content_hash: str):
        self.id, self.display_name, self.category = asset_id, display_name, category
        self.description = f"Imported from {Path(report.path).name} ({report.faces} triangles)."
        self.mesh, self.hull, self.report, self.content_hash = mesh, hull, report, content_hash
        self.params = (
            ParamSpec("mass_kg", round(report.mass_kg, 6), "kg", 0.001, 200.0, "mass of the item"),
            ParamSpec("friction", 0.6, "", 0.05, 2.0, "sliding friction of its surface"),
        )

    def layout(self, p: Mapping[str, Any]) -> Link:
        visual = Part("visual", "mesh", (), rgba=STEEL, contact=False, mass_kg=0.0, mesh=self.mesh)
        collision = Part("collision", "mesh", (), rgba=(0.9, 0.4, 0.1, 0.3), friction=p["friction"], mesh=self.hull,
                         shown=False)
        return Link("item", (visual, collision), p["mass_kg"])

    def affordances(self, p: Mapping[str, Any]) -> list[Affordance]:
        x, y, z = self.mesh.extents
        return [Affordance("contact", "hull", (0.0, 0.0, float(z)), FACE_UP, (float(x), float(y)),
                           data={"geom": "collision"})]
