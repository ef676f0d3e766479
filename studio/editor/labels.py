"""Field labels a therapist reads: words instead of code names, the unit in brackets once
(`mass_kg` with unit kg reads "mass [kg]", `min_force_n` reads "min force [N]")."""

from __future__ import annotations

# Name suffixes that only repeat the unit (the unit itself is shown in brackets).
_UNIT_WORDS = {"m", "mm", "cm", "kg", "n", "nm", "s", "deg", "rad", "per", "hz", "pa", "m2", "m3"}
# Units read off a name's suffix when the schema gives none.
_SUFFIX_UNITS = (("_n_per_m", "N/m"), ("_rad", "rad"), ("_deg", "deg"), ("_kg", "kg"), ("_m", "m"),
                 ("_n", "N"), ("_s", "s"))


def unit_from_name(name: str) -> str:
    return next((unit for suffix, unit in _SUFFIX_UNITS if name.endswith(suffix)), "")


def friendly_label(name: str, unit: str | None = None) -> str:
    """`name` in words with `unit` (else the unit its suffix names) in brackets."""
    unit = unit_from_name(name) if unit is None else unit
    words = name.split("_")
    while len(words) > 1 and words[-1].lower() in _UNIT_WORDS:
        words.pop()
    text = " ".join(words)
    return f"{text} [{unit}]" if unit else text
