"""Thumbnails: rendered offscreen by MuJoCo, one per item, distinct, cached outside the repository."""

from __future__ import annotations

import itertools

import cv2
import numpy as np
import pytest

import assets
from assets import thumbnails

SIZE = 64


@pytest.fixture(autouse=True)
def private_cache(tmp_path, monkeypatch):
    monkeypatch.setenv("REHAB_STUDIO_CACHE", str(tmp_path))
    monkeypatch.setattr(thumbnails, "_MEMORY", {})


def decode(png: bytes) -> np.ndarray:
    image = cv2.imdecode(np.frombuffer(png, np.uint8), cv2.IMREAD_COLOR)
    assert image is not None
    return image


def test_every_item_has_a_distinct_thumbnail_that_shows_it():
    images = {}
    for asset in assets.all_assets():
        image = decode(assets.thumbnail(asset, SIZE))
        assert image.shape == (SIZE, SIZE, 3)
        background = image[0, 0].astype(int)
        covered = (np.abs(image.astype(int) - background).sum(axis=2) > 30).mean()
        assert 0.03 < covered < 0.95, f"{asset.id} covers {covered:.0%} of its thumbnail"
        images[asset.id] = image.astype(int)
    for (a, ia), (b, ib) in itertools.combinations(images.items(), 2):
        assert np.abs(ia - ib).mean() > 2.0, f"{a} and {b} look the same"


def test_parameters_change_the_thumbnail():
    table = assets.get("table")
    low = decode(assets.thumbnail(table, SIZE, {"height_m": 0.4, "width_m": 2.5}))
    default = decode(assets.thumbnail(table, SIZE))
    assert np.abs(low.astype(int) - default.astype(int)).mean() > 2.0


def test_thumbnails_are_cached_on_disk_by_id_and_params(tmp_path):
    crate = assets.get("crate")
    png = assets.thumbnail(crate, SIZE, {"mass_kg": 7.0})
    files = list((tmp_path / "thumbnails").glob("crate-*.png"))
    assert len(files) == 1 and files[0].read_bytes() == png
    files[0].write_bytes(b"cached")  # a later process reads the file instead of rendering
    thumbnails._MEMORY.clear()
    assert assets.thumbnail(crate, SIZE, {"mass_kg": 7.0}) == b"cached"
    assert assets.thumbnail(crate, SIZE, {"mass_kg": 8.0}) != b"cached"


def test_bad_size_and_params_are_refused():
    with pytest.raises(ValueError, match="size: must be a whole number between 16 and 1024"):
        assets.thumbnail(assets.get("crate"), 4)
    with pytest.raises(assets.ParamError, match="mass_kg: must be between 0.5 and 25"):
        assets.thumbnail(assets.get("crate"), SIZE, {"mass_kg": 40})
