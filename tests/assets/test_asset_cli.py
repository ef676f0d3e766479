"""`rehab-studio assets [--json] [--category C]`."""

from __future__ import annotations

import json

import assets
from studio.cli import main


def test_json_lists_every_item_with_its_parameters(capsys):
    assert main(["assets", "--json"]) == 0
    items = json.loads(capsys.readouterr().out)
    assert [i["id"] for i in items] == [a.id for a in assets.all_assets()]
    crate = next(i for i in items if i["id"] == "crate")
    mass = next(p for p in crate["params"] if p["name"] == "mass_kg")
    assert (mass["default"], mass["minimum"], mass["maximum"], mass["unit"]) == (5.0, 0.5, 25.0, "kg")
    assert {"kind": "grasp", "name": "left", "joint": None} in crate["affordances"]


def test_category_filter(capsys):
    assert main(["assets", "--json", "--category", "tool"]) == 0
    items = json.loads(capsys.readouterr().out)
    assert items and all(i["is_tool"] and i["category"] == "tool" for i in items)
    assert {"paint_roller", "handle_grip", "ft_sensor_flange"} <= {i["id"] for i in items}


def test_text_output_shows_ranges(capsys):
    assert main(["assets", "--category", "FCE"]) == 0
    out = capsys.readouterr().out
    assert "crate" in out and "mass_kg = 5 kg  [0.5..25]" in out and "paint_roller" not in out


def test_unknown_category_is_invalid_input(capsys):
    assert main(["assets", "--category", "toys"]) == 2
    err = capsys.readouterr().err
    assert "--category: must be one of FCE, ADL, tool, furniture" in err and len(err.strip().splitlines()) == 1
