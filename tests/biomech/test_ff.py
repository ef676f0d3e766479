"""Fasano-Franceschini statistic: the R package's values, an independent brute force, the
thesis's kstest3d run by Octave, and fast == brute on data with ties."""

import csv
import math

import numpy as np
import pytest

from studio.biomech import fasano_franceschini
from studio.biomech.ff import OrthantCounter
from biomech_helpers import FIXTURES, numpy_reference


@pytest.mark.parametrize("method", ["fast", "brute"])
def test_statistic_equals_r_package(r_cases, method):
    for name, (a, b, row) in r_cases.items():
        r = fasano_franceschini(a, b, method=method)
        assert r.statistic == int(row["statistic"]), name
        assert r.D == pytest.approx(r.statistic / (2 * len(a) * len(b)), rel=1e-15)
        assert r.Zn == pytest.approx(math.sqrt(len(a) * len(b) / (len(a) + len(b))) * r.D)


def test_statistic_equals_numpy_definition(r_cases):
    for name in ("2d_int_ties", "3d_discrete", "3d_shared_rows", "3d_unequal"):
        a, b, _ = r_cases[name]
        for convention in ("r", "thesis"):
            d1, d2 = numpy_reference(a, b, convention)
            r = fasano_franceschini(a, b, convention=convention, method="fast")
            assert r.D1 == pytest.approx(d1, abs=1e-14) and r.D2 == pytest.approx(d2, abs=1e-14)
            assert r.D == pytest.approx((d1 + d2) / 2, abs=1e-14)


def test_thesis_convention_equals_octave_kstest3d():
    rows = list(csv.DictReader(open(FIXTURES / "kstest3d_reference.csv")))
    assert len(rows) == 4
    for row in rows:
        v = {k: float(x) for k, x in row.items()}

        def sample(n, p, q, r):
            i = np.arange(1, int(n) + 1)
            return np.column_stack([
                (np.mod(i * p, v["u"]) + (v["offset"] if p == v["p1"] else 0)) * v["scale"],
                np.mod(i * q, v["v"]) * v["scale"], np.mod(i * r, v["w"]) * v["scale"]])

        a = sample(v["n1"], v["p1"], v["q1"], v["r1"])
        b = sample(v["n2"], v["p2"], v["q2"], v["r2"])
        r = fasano_franceschini(a, b, convention="thesis")
        assert r.D == pytest.approx(v["D"], abs=1e-12)
        assert r.Zn == pytest.approx(v["Zn"], abs=1e-12)
        assert r.correlation == pytest.approx(v["rr"], abs=1e-12)


@pytest.mark.parametrize("d", [2, 3])
def test_fast_counts_equal_brute_with_ties(d):
    rng = np.random.default_rng(d)
    for trial in range(30):
        n = int(rng.integers(2, 400))
        levels = int(rng.integers(1, 9))
        pts = (rng.integers(0, levels, size=(n, d)).astype(float) if trial % 2
               else np.round(rng.normal(size=(n, d)), 1))
        w = rng.integers(0, 4, size=n)
        fast = OrthantCounter(pts, "fast").counts(w)
        brute = OrthantCounter(pts, "brute").counts(w)
        np.testing.assert_array_equal(fast, brute)


def test_large_fast_statistic_matches_brute_on_subsample():
    rng = np.random.default_rng(5)
    a = np.round(rng.normal(size=(1500, 3)), 2)
    b = np.round(rng.normal(0.05, 1, size=(1300, 3)), 2)
    assert fasano_franceschini(a, b, method="fast").statistic == \
        fasano_franceschini(a, b, method="brute").statistic


def test_statistic_is_symmetric_and_zero_for_identical_samples():
    rng = np.random.default_rng(2)
    a, b = rng.normal(size=(70, 3)), rng.normal(size=(90, 3))
    assert fasano_franceschini(a, b).statistic == fasano_franceschini(b, a).statistic
    assert fasano_franceschini(a, a.copy()).statistic == 0


def test_four_dimensions_use_brute_force():
    rng = np.random.default_rng(3)
    a, b = rng.normal(size=(30, 4)), rng.normal(size=(25, 4))
    d1, d2 = numpy_reference(a, b)
    assert fasano_franceschini(a, b).D == pytest.approx((d1 + d2) / 2, abs=1e-14)


def test_bad_input_names_the_field():
    with pytest.raises(ValueError, match=r"b: must have the same number of columns"):
        fasano_franceschini(np.zeros((5, 3)), np.zeros((5, 2)))
    with pytest.raises(ValueError, match=r"a\[1, 2\]: must be finite"):
        fasano_franceschini([[0, 0, 0], [0, 0, np.nan]], np.zeros((3, 3)))
    with pytest.raises(ValueError, match="convention"):
        fasano_franceschini(np.zeros((3, 3)), np.zeros((3, 3)), convention="matlab")
    with pytest.raises(ValueError, match="permutations"):
        fasano_franceschini(np.zeros((3, 3)), np.zeros((3, 3)), permutations=-1)
