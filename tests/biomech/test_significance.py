"""thesis_table_significance vs the thesis's kstest3dSL run in GNU Octave."""

import csv
import shutil
import subprocess
import warnings

import numpy as np
import pytest

from studio.biomech import thesis_table_significance
from studio.biomech.significance import (CORRELATIONS, N_VALUES, SIGNIFICANCE_LEVELS, ZN_TABLE,
                                         ThesisTableWarning, table_critical_zn,
                                         table_says_similar, thesis_table_lookup)
from biomech_helpers import FIXTURES


def _check(got: float, ref: float):
    if np.isnan(ref):
        assert np.isnan(got)
    elif abs(ref) <= 1000:
        assert abs(got - ref) <= 1e-6
    else:  # wild extrapolations (|level| > 1000 %): ill-conditioned, compare relatively
        assert abs(got - ref) <= 1e-9 * abs(ref)


def test_equals_octave_kstest3dsl_on_grid():
    rows = list(csv.DictReader(open(FIXTURES / "kstest3dsl_reference.csv")))
    assert len(rows) == 13 ** 3
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ThesisTableWarning)
        for r in rows:
            _check(thesis_table_significance(float(r["n"]), float(r["zn"]), float(r["cc"])),
                   float(r["sl"]))


def test_table_entries_are_reproduced_at_grid_points():
    # cc = 0 and 0.5 columns are strictly increasing, so the inverse returns the level itself.
    for i, n in enumerate(N_VALUES):
        for c in (0, 1):
            for k, level in enumerate(SIGNIFICANCE_LEVELS):
                got = thesis_table_significance(n, ZN_TABLE[i, k, c], CORRELATIONS[c])
                assert got == pytest.approx(level, abs=1e-9)


def test_flags_outside_the_tables():
    with pytest.warns(ThesisTableWarning, match="outside the tables' 10..500"):
        thesis_table_significance(700, 1.5, 0.2)
    with pytest.warns(ThesisTableWarning, match="outside 0..100"):
        thesis_table_significance(100, 3.0, 0.2)
    look = thesis_table_lookup(100, 1.5, 0.2)
    assert not look.flagged and 0 < look.percent < 100
    assert thesis_table_lookup(200, 1.4, 0.8).flagged  # repeated 1.32 in the printed table


def test_verdict_is_robust_to_extrapolation():
    assert table_says_similar(100, 1.0, 0.1)
    assert not table_says_similar(100, 5.0, 0.1)  # the raw look-up extrapolates here
    assert table_critical_zn(50, 0.0, 95) == pytest.approx(1.63)


@pytest.mark.skipif(shutil.which("octave") is None, reason="GNU Octave not installed")
def test_live_octave_agrees(tmp_path):
    rng = np.random.default_rng(0)
    pts = np.column_stack([rng.uniform(12, 480, 6), rng.uniform(0.9, 1.7, 6),
                           rng.uniform(0, 0.85, 6)])
    calls = "; ".join(f"printf('%.17g\\n', kstest3dSL({n:.17g}, {z:.17g}, {c:.17g}))"
                      for n, z, c in pts)
    out = subprocess.run(["octave", "--no-gui", "--quiet", "--eval",
                          f"addpath('{FIXTURES}'); {calls}"],
                         capture_output=True, text=True, timeout=120, check=True).stdout
    refs = [float(x) for x in out.split()]
    with warnings.catch_warnings():
        warnings.simplefilter("ignore", ThesisTableWarning)
        for (n, z, c), ref in zip(pts, refs, strict=True):
            _check(thesis_table_significance(n, z, c), ref)
