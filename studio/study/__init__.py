"""The thesis's experiments rerun end to end: `rehab-studio study chN`.

Each chapter is a module `studio/study/chN.py` (found by name, like the CLI's commands) exposing

    CHAPTER = Chapter(name="ch5", title="Impedance learning on the drawer", run=run)

    def run(out_dir: Path, *, quick: bool, seed: int) -> StudyResult:
        rec = recordings(out_dir)            # record every session folder under here
        ...                                  # demonstrate / learn / trials through studio.session
        return StudyResult(ours={...}, thesis={...}, rows=[{...}], figures={"fig5_8": fig},
                           differences=["..."], findings=[Finding("rho > 0", True, "...")],
                           tables={"per_fold": [...]}, protocol={"demonstrations": 5, ...})

`run` must be deterministic for a seed (derive every part's seed with `child_seed(seed, "demo", i)`),
import heavy libraries inside itself, and keep `--quick` under ~30 s. `run_study` times it and
writes the folder (`common.write_study`): report.html, numbers.json, table.csv (+ tables/*.csv),
figures/*.svg and *.png, recordings/.
"""
from __future__ import annotations

import importlib
import pkgutil
import re
import time
from pathlib import Path

from .common import Chapter, Finding, StudyResult, child_seed, recordings, write_study

__all__ = ["Chapter", "Finding", "StudyResult", "child_seed", "recordings", "write_study", "names", "chapter",
           "run_study"]

_NAME = re.compile(r"^ch\d+$")


def names() -> list[str]:
    """The chapters there are (module names; nothing is imported)."""
    return sorted((m.name for m in pkgutil.iter_modules(__path__) if _NAME.match(m.name)), key=lambda n: int(n[2:]))


def chapter(name: str) -> Chapter:
    known = names()
    if name not in known:
        raise ValueError(f"chapter: must be one of {', '.join(known)} (got {name!r})")
    module = importlib.import_module(f"{__name__}.{name}")
    found = getattr(module, "CHAPTER", None)
    if not isinstance(found, Chapter) or found.name != name:
        raise RuntimeError(f"studio.study.{name}: CHAPTER must be a Chapter named {name!r}")
    return found


def run_study(name: str, out_dir, *, quick: bool = False, seed: int = 0) -> dict:
    """Run chapter `name` into `out_dir` and write its folder; returns the numbers document plus
    `wall_s` and `out_dir`."""
    import matplotlib

    matplotlib.use("Agg")
    found = chapter(name)
    out = Path(out_dir)
    _clear_previous(out)
    out.mkdir(parents=True, exist_ok=True)
    started = time.perf_counter()
    result = found.run(out, quick=quick, seed=seed)
    wall = time.perf_counter() - started
    document = write_study(out, found, result, quick=quick, seed=seed, wall_s=wall)
    return {**document, "wall_s": round(wall, 2), "out_dir": str(out)}


def _clear_previous(out: Path) -> None:
    """A study folder written before (it has numbers.json) is rewritten: its recordings, figures
    and tables go. Any other non-empty folder is refused, so nothing of someone else's is lost."""
    import shutil

    if not out.exists() or not any(out.iterdir()):
        return
    if not (out / "numbers.json").is_file():
        raise ValueError(f"-o: {out} is not empty and holds no earlier study (numbers.json); choose a new folder")
    for name in ("recordings", "figures", "tables"):
        if (out / name).is_dir():
            shutil.rmtree(out / name)
