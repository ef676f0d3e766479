import csv
import sys
from pathlib import Path

import numpy as np
import pytest

sys.path.insert(0, str(Path(__file__).parent))

from biomech_helpers import FIXTURES  # noqa: E402


def _r_cases():
    data = list(csv.DictReader(open(FIXTURES / "ff_reference_data.csv")))
    out = {}
    for r in csv.DictReader(open(FIXTURES / "ff_reference_results.csv")):
        cols = ["x1", "x2", "x3"][: int(r["d"])]
        a = np.array([[float(x[c]) for c in cols] for x in data
                      if x["case"] == r["case"] and x["sample"] == "a"])
        b = np.array([[float(x[c]) for c in cols] for x in data
                      if x["case"] == r["case"] and x["sample"] == "b"])
        out[r["case"]] = (a, b, r)
    return out


@pytest.fixture(scope="session")
def r_cases():
    """{case: (a, b, result row)} from the R package fasano.franceschini.test (fixture)."""
    return _r_cases()
