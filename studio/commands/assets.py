"""`rehab-studio assets`: list the asset library (ids, categories, parameters with units and ranges)."""

from __future__ import annotations

from studio.commands._output import add_json_flag, emit


def register(subparsers) -> None:
    parser = subparsers.add_parser("assets", help="list the asset library",
                                   description="List the library's items with their parameters (SI units, "
                                               "defaults and valid ranges) and affordances.")
    parser.add_argument("--category", help="only this category (FCE, ADL, tool, furniture)")
    add_json_flag(parser)
    parser.set_defaults(run=run)


def run(args) -> int:
    import assets

    category = args.category
    if category is not None and category not in assets.CATEGORIES:
        raise ValueError(f"--category: must be one of {', '.join(assets.CATEGORIES)} (got {category!r})")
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
                    "description": s.description} for s in asset.params],
        "affordances": [{"kind": a.kind, "name": a.name, "joint": a.joint} for a in asset.affordances(params)],
    }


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
            lines.append(f"{'':<{width}}    {p['name']} = {_num(p['default'])}{unit}  [{rule}]")
    return "\n".join(lines)


def _num(value) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:g}"
    return str(value).lower() if isinstance(value, bool) else str(value)
