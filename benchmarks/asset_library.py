# Named asset_library.py, not assets.py: a script named like the package would shadow it when run.
"""Speed of the asset library: geometry, MuJoCo build + compile, export, thumbnail render (uncached)
per item, and the import of user meshes of growing size. Prints milliseconds (median of repeats)."""

from __future__ import annotations

import os
import statistics
import tempfile
import time
from pathlib import Path

os.environ.setdefault("MUJOCO_GL", "egl")

import mujoco  # noqa: E402
import trimesh  # noqa: E402

import assets  # noqa: E402
from assets import thumbnails  # noqa: E402


def ms(func, repeats: int = 5) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        func()
        times.append((time.perf_counter() - start) * 1000)
    return statistics.median(times)


def build_and_compile(asset, params):
    spec = mujoco.MjSpec()
    asset.build(spec, spec.worldbody.add_body(name="b"), params, "o/")
    spec.compile()


def main() -> None:
    tmp = Path(tempfile.mkdtemp(prefix="assets-bench-"))
    os.environ["REHAB_STUDIO_CACHE"] = str(tmp / "cache")
    print(f"{'item':<20} {'meshes':>8} {'compile':>8} {'glb':>8} {'stl':>8} {'thumb128':>9}  (ms)")
    for asset in assets.all_assets():
        params = asset.resolve()

        def thumb():
            thumbnails._MEMORY.clear()
            thumbnails.render(asset, params, 128)

        print(f"{asset.id:<20} {ms(lambda: asset.meshes(params)):8.2f} {ms(lambda: build_and_compile(asset, params)):8.2f}"
              f" {ms(lambda: assets.export(asset, params, tmp / 'x.glb')):8.2f}"
              f" {ms(lambda: assets.export(asset, params, tmp / 'x.stl')):8.2f} {ms(thumb, 3):9.1f}")
    print(f"\n{'mesh import':<20} {'faces':>8} {'import':>8} {'compile':>8}  (ms)")
    for subdivisions in (2, 4, 6):
        mesh = trimesh.creation.icosphere(subdivisions=subdivisions, radius=0.1)
        path = tmp / f"sphere{subdivisions}.stl"
        mesh.export(path)
        imported = assets.import_mesh(path)
        print(f"{path.name:<20} {len(mesh.faces):8d} {ms(lambda: assets.import_mesh(path), 3):8.1f}"
              f" {ms(lambda: build_and_compile(imported, imported.resolve()), 3):8.1f}")


if __name__ == "__main__":
    main()
