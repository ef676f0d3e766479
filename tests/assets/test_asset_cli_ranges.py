"""Issue 15, items 14 and 17 (`assets` CLI): the range shown is the range enforced; angles in degrees."""

import json
import math

import pytest

import assets
from assets.base import ParamError
from studio.cli import main


def test_the_dependent_limit_is_the_one_resolve_enforces():
    drawer = assets.get("drawer_cabinet")
    low, high, rule = drawer.range_at_defaults("travel_m")
    specs = drawer.param_specs()
    assert low == pytest.approx(specs["patient_spring_rest_m"].default, abs=1e-6)  # rest <= travel
    assert high == pytest.approx(specs["depth_m"].default - 0.08, abs=1e-6)
    assert "patient_spring_rest_m must be at most travel_m" in rule and "depth_m - 0.08 m" in rule
    drawer.resolve({"travel_m": high})
    drawer.resolve({"travel_m": low})
    with pytest.raises(ParamError, match="travel_m"):
        drawer.resolve({"travel_m": high + 1e-3})
    with pytest.raises(ParamError, match="patient_spring_rest_m"):
        drawer.resolve({"travel_m": low - 1e-3})
    assert drawer.range_at_defaults("width_m") is None  # nothing narrows it


def test_every_range_shown_is_accepted_at_its_ends(capsys):
    assert main(["assets", "--json"]) == 0
    for item in json.loads(capsys.readouterr().out):
        asset = assets.get(item["id"])
        for p in item["params"]:
            shown = p["range_at_defaults"] or ({"minimum": p["minimum"], "maximum": p["maximum"]}
                                               if p["minimum"] is not None else None)
            if shown is None or p["choices"] or isinstance(p["default"], bool):
                continue
            for end in (shown["minimum"], shown["maximum"]):  # 6 significant digits, rounded inwards
                value = end if isinstance(p["default"], float) else int(end)
                nudge = 1e-5 * max(1.0, abs(value)) if isinstance(p["default"], float) else 0
                value = min(max(value, shown["minimum"] + nudge), shown["maximum"] - nudge)
                asset.resolve({p["name"]: value})


def test_text_shows_the_dependent_limit_where_the_range_is_shown(capsys):
    assert main(["assets", "--category", "ADL"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if ln.strip().startswith("travel_m ="))
    assert "[0.05..0.9]" in line and "with the other defaults 0.2..0.42: " in line
    assert "must be at most depth_m - 0.08 m" in line


def test_angles_are_shown_in_degrees(capsys):
    assert main(["assets", "--category", "ADL"]) == 0
    line = next(ln for ln in capsys.readouterr().out.splitlines() if "angle_limit_rad" in ln)
    assert "= 90 deg (1.571 rad)" in line and f"[{math.degrees(0.1):.4g}..90 deg]" in line
    assert main(["assets", "--json"]) == 0
    bar = next(i for i in json.loads(capsys.readouterr().out) if i["id"] == "cooperative_bar")
    angle = next(p for p in bar["params"] if p["name"] == "angle_limit_rad")
    assert angle["unit"] == "rad" and angle["default"] == pytest.approx(math.pi / 2)  # the data stays SI
    assert angle["display"] == {"unit": "deg", "default": 90.0, "minimum": 5.73, "maximum": 90.0}
