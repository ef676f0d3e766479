"""`rehab-studio assets`: list the asset library (ids, categories, parameters with units and ranges)."""

from __future__ import annotations

import math

from studio.commands._input import choose
from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser("assets", help="list the asset library",
                                   description="List the library's items with their parameters (SI units, "
                                               "defaults and valid ranges) and affordances.")
    parser.add_argument("--category", help="only this category (FCE, ADL, tool, furniture; any case)")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    import assets

    category = args.category
    if category is not None:
        category = choose("--category", category, assets.CATEGORIES)
    items = [a for a in assets.all_assets() if category is None or a.category == category]
    emit(args, [describe(a) for a in items], as_text)
    return 0


def describe(asset) -> dict:
    params = asset.resolve()
    return {
        "id": asset.id,
        "display_name": asset.display_name,
        "category": asset.category,
        "is_tool": asset.is_tool,
        "description": asset.description,
        "params": [{"name": s.name, "default": s.default, "unit": s.unit, "minimum": s.minimum,
                    "maximum": s.maximum, "choices": list(s.choices) if s.choices else None,
                    "description": s.description, "range_at_defaults": _range_at_defaults(asset, s.name),
                    **({"display": _degrees(s)} if s.unit == "rad" else {})} for s in asset.params],
        "affordances": [{"kind": a.kind, "name": a.name, "joint": a.joint} for a in asset.affordances(params)],
    }


def _range_at_defaults(asset, name: str) -> dict | None:
    """The range a rule between parameters leaves this one when the others keep their defaults."""
    narrowed = asset.range_at_defaults(name)
    if narrowed is None:
        return None
    low, high, rule = narrowed
    return {"minimum": float(f"{low:.6g}"), "maximum": float(f"{high:.6g}"), "rule": rule}


def _degrees(spec) -> dict:
    """An angle for people: degrees (the document keeps radians)."""
    return {"unit": "deg", **{k: None if v is None else round(math.degrees(v), 2)
                              for k, v in (("default", spec.default), ("minimum", spec.minimum),
                                           ("maximum", spec.maximum))}}


def as_text(items: list[dict]) -> str:
    if not items:
        return "no assets"
    lines = []
    width = max(len(item["id"]) for item in items)
    for item in items:
        lines.append(f"{item['id']:<{width}}  {item['category']:<9}  {item['display_name']}")
        for p in item["params"]:
            if p["choices"]:
                rule = " | ".join(p["choices"])
            elif p["minimum"] is not None or p["maximum"] is not None:
                rule = f"{_num(p['minimum'])}..{_num(p['maximum'])}"
            else:
                rule = "true | false"
            unit = f" {p['unit']}" if p["unit"] else ""
            value = f"{_num(p['default'])}{unit}"
            if "display" in p:  # angles in degrees, the stored radians beside them
                d = p["display"]
                value = f"{_num(d['default'])} deg ({_num(p['default'])} rad)"
                rule = f"{_num(d['minimum'])}..{_num(d['maximum'])} deg"
            line = f"{'':<{width}}    {p['name']} = {value}  [{rule}]"
            narrowed = p["range_at_defaults"]
            if narrowed:
                line += (f"  with the other defaults {_num(narrowed['minimum'])}..{_num(narrowed['maximum'])}: "
                         f"{narrowed['rule']}")
            lines.append(line)
    return "\n".join(lines)


def _num(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value).lower() if isinstance(value, bool) else str(value)
