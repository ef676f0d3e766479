"""Importing a user's mesh: good files in every format, and many bad files that must each be refused
with a ValueError naming the file and the problem (never another exception)."""

from __future__ import annotations

import re
import struct

import mujoco
import numpy as np
import pytest
import trimesh
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

import assets
from assets import MeshImportError

FORMATS = ["stl", "obj", "ply", "glb"]
BOX = (0.1, 0.2, 0.3)


def write(path, mesh, kind=None):
    data = mesh.export(file_type=kind or path.suffix[1:])
    path.write_bytes(data if isinstance(data, bytes) else data.encode())
    return path


def box(scale=1.0):
    mesh = trimesh.creation.box(extents=BOX)
    mesh.apply_scale(scale)
    mesh.apply_translation([0.5 * scale, -0.2 * scale, 1.0 * scale])  # off the origin on purpose
    return mesh


@pytest.mark.parametrize("kind", FORMATS)
def test_a_good_file_imports_with_mass_from_volume_and_a_hull(kind, tmp_path):
    asset = assets.import_mesh(write(tmp_path / f"block.{kind}", box()), density_kg_per_m3=1000.0)
    report = asset.report
    assert report.watertight and report.mass_source == "density"
    assert report.volume_m3 == pytest.approx(np.prod(BOX), rel=1e-6)
    assert report.mass_kg == pytest.approx(1000.0 * np.prod(BOX), rel=1e-6)
    np.testing.assert_allclose(report.extents_m, BOX, atol=1e-6)
    assert asset.id == "custom_block" and asset.resolve()["mass_kg"] == pytest.approx(report.mass_kg, rel=1e-5)
    lo, hi = asset.mesh.bounds  # origin moved under the centre, on the bottom
    np.testing.assert_allclose([(lo[0] + hi[0]) / 2, (lo[1] + hi[1]) / 2, lo[2]], 0.0, atol=1e-9)
    assert asset.hull.is_convex and asset.hull.is_watertight


def test_millimetre_file_with_unit_scale_and_a_compiled_mass(tmp_path):
    ring = trimesh.creation.annulus(r_min=20.0, r_max=40.0, height=30.0)  # mm, not convex
    asset = assets.import_mesh(write(tmp_path / "ring.stl", ring), unit_scale=0.001, density_kg_per_m3=1200.0)
    volume = np.pi * (0.04 ** 2 - 0.02 ** 2) * 0.03
    assert asset.report.volume_m3 == pytest.approx(volume, rel=0.02)  # a 32-sided polygon ring
    assert asset.hull.volume > asset.report.volume_m3  # the hull fills the hole
    spec = mujoco.MjSpec()
    body = spec.worldbody.add_body(name="ring")
    body.add_freejoint()
    asset.build(spec, body, asset.resolve({"mass_kg": 0.7}), "ring/")
    model = spec.compile()
    assert model.body("ring").mass[0] == pytest.approx(0.7)
    assert model.geom_contype[model.geom("ring/visual").id] == 0
    assert model.geom_contype[model.geom("ring/collision").id] == 1
    assert set(asset.meshes(asset.resolve())) == {"visual"}


def test_an_open_mesh_imports_only_with_a_given_mass(tmp_path):
    mesh = trimesh.creation.box(extents=BOX)
    mesh.update_faces(np.arange(10))  # two triangles missing: a hole
    path = write(tmp_path / "open.obj", mesh)
    with pytest.raises(MeshImportError, match=r"open\.obj: is not watertight \(\d+ open edges\).*give mass_kg"):
        assets.import_mesh(path)
    asset = assets.import_mesh(path, mass_kg=2.0)
    assert not asset.report.watertight and asset.report.volume_m3 is None
    assert asset.report.mass_source == "given" and asset.resolve()["mass_kg"] == 2.0
    spec = mujoco.MjSpec()
    asset.build(spec, spec.worldbody.add_body(name="b"), asset.resolve(), "o/")
    spec.compile()


def test_imported_item_registers_exports_and_has_a_thumbnail(tmp_path, monkeypatch):
    monkeypatch.setenv("REHAB_STUDIO_CACHE", str(tmp_path / "cache"))
    asset = assets.import_mesh(write(tmp_path / "My Block!.glb", box()), asset_id="custom_test_block")
    assets.register(asset)
    assert assets.get("custom_test_block") is asset
    path = assets.export(asset, None, tmp_path / "again.stl")
    assert trimesh.load(path).is_watertight
    assert assets.thumbnail(asset, 32)[:8] == b"\x89PNG\r\n\x1a\n"


def stl_with_nan(path):
    data = bytearray(box().export(file_type="stl"))
    data[84 + 12:84 + 16] = struct.pack("<f", float("nan"))  # first vertex of the first triangle
    path.write_bytes(bytes(data))
    return path


def bad_files(tmp):
    """(file, options, expected message) for every way a file can be bad."""
    cases = []
    for kind in FORMATS:
        good = box().export(file_type=kind)
        good = good if isinstance(good, bytes) else good.encode()
        (tmp / f"garbage.{kind}").write_bytes(np.random.default_rng(1).bytes(3000))
        (tmp / f"empty.{kind}").write_bytes(b"")
        (tmp / f"truncated.{kind}").write_bytes(good[: len(good) // 2])
        flat = trimesh.Trimesh([[0, 0, 0], [0.1, 0, 0], [0, 0.1, 0], [0.1, 0.1, 0]], [[0, 1, 2], [1, 3, 2]])
        write(tmp / f"flat.{kind}", flat)
        write(tmp / f"millimetres.{kind}", box(1000.0))
        write(tmp / f"tiny.{kind}", box(0.01))
        cases += [
            (f"garbage.{kind}", {}, r"(cannot be read|not a|no triangles|truncated)"),
            (f"empty.{kind}", {}, r"is empty"),
            (f"truncated.{kind}", {}, r"(truncated|cannot be read|no triangles|not watertight)"),
            (f"flat.{kind}", {}, r"has no volume"),
            (f"millimetres.{kind}", {}, r"too large .*try unit_scale=0\.001"),
            (f"tiny.{kind}", {}, r"too small"),
            (f"millimetres.{kind}", {"max_bytes": 100}, r"over the import limit of 100 bytes"),
            (f"millimetres.{kind}", {"unit_scale": 0.001, "max_faces": 6}, r"(12 triangles|declares 12), over the limit of 6"),
        ]
    (tmp / "nan.obj").write_text("v nan 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\nf 1 2 3\nf 1 3 4\nf 1 2 4\nf 2 3 4\n")
    stl_with_nan(tmp / "nan.stl")
    (tmp / "inf.obj").write_text("v inf 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n")
    (tmp / "badref.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 9\n")
    (tmp / "ascii.stl").write_text("solid x\n nothing useful\nendsolid x\n")
    (tmp / "huge.ply").write_bytes(b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n"
                                   b"property float x\nproperty float y\nproperty float z\n"
                                   b"element face 99999999\nproperty list uchar int vertex_indices\nend_header\n")
    (tmp / "model.fbx").write_bytes(b"Kaydara FBX Binary")
    (tmp / "noext").write_bytes(b"solid")
    (tmp / "folder.stl").mkdir()
    write(tmp / "ok.stl", box())
    cases += [
        ("nan.obj", {}, r"1 vertex with NaN or infinite"), ("nan.stl", {}, r"1 vertex with NaN or infinite"),
        ("inf.obj", {}, r"NaN or infinite"), ("badref.obj", {}, r"cannot be read as OBJ|refer to vertices"),
        ("ascii.stl", {}, r"no triangles|cannot be read"), ("huge.ply", {}, r"declares 99999999 triangles"),
        ("model.fbx", {}, r"unsupported file type '\.fbx'"), ("noext", {}, r"unsupported file type \(no suffix\)"),
        ("folder.stl", {}, r"not a regular file"), ("missing.stl", {}, r"no such file"),
        ("ok.stl", {"unit_scale": 0.0}, r"unit_scale: must be a finite number > 0"),
        ("ok.stl", {"unit_scale": float("nan")}, r"unit_scale: must be a finite number > 0"),
        ("ok.stl", {"density_kg_per_m3": -1.0}, r"density_kg_per_m3: must be"),
        ("ok.stl", {"mass_kg": 1e6}, r"mass_kg: must be between"),
        ("ok.stl", {"category": "toy"}, r"category: must be one of"),
        ("ok.stl", {"density_kg_per_m3": 1e-3}, r"too light to simulate"),
    ]
    return cases


def test_every_bad_file_is_refused_with_its_name_and_problem(tmp_path):
    for name, options, expected in bad_files(tmp_path):
        path = tmp_path / name
        with pytest.raises(MeshImportError) as caught:
            assets.import_mesh(path, **options)
        message = str(caught.value)
        assert isinstance(caught.value, ValueError)
        assert message.startswith(f"{path}: "), message
        assert re.search(expected, message), f"{name} {options}: {message}"


@settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.function_scoped_fixture])
@given(data=st.binary(max_size=600), kind=st.sampled_from(FORMATS), header=st.sampled_from(
    [b"", b"solid ", b"ply\n", b"glTF", b"v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n"]))
def test_random_bytes_never_crash_the_importer(tmp_path_factory, data, kind, header):
    path = tmp_path_factory.mktemp("fuzz") / f"random.{kind}"
    path.write_bytes(header + data)
    try:
        assets.import_mesh(path)
    except MeshImportError as exc:
        assert str(exc).startswith(f"{path}: ")


def test_corrupting_a_good_stl_never_crashes(tmp_path):
    good = bytearray(box().export(file_type="stl"))
    rng = np.random.default_rng(7)
    for trial in range(40):
        bad = bytearray(good)
        for i in rng.integers(0, len(bad), size=int(rng.integers(1, 40))):
            bad[i] = int(rng.integers(0, 256))
        path = tmp_path / f"corrupt{trial}.stl"
        path.write_bytes(bytes(bad[: int(rng.integers(1, len(bad) + 1))]))
        try:
            assets.import_mesh(path)
        except MeshImportError as exc:
            assert str(exc).startswith(f"{path}: ")
