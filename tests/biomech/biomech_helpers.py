"""Shared helpers for tests/biomech (importable: conftest puts this folder on sys.path)."""

from pathlib import Path

import numpy as np

FIXTURES = Path(__file__).parent / "fixtures"


def numpy_reference(a, b, convention="r"):
    """Straight from the definition: for every origin, per orthant fractions, O(N^2 d)."""
    n1, n2 = len(a), len(b)
    d = a.shape[1]

    def fractions(origin, s, norm):
        greater, less = s > origin, s < origin
        out = []
        for k in range(2 ** d):
            mask = np.ones(len(s), dtype=bool)
            for c in range(d):
                mask &= greater[:, c] if (k >> (d - 1 - c)) & 1 else less[:, c]
            out.append(mask.sum() / norm)
        return np.array(out)

    own = (n1 - 1, n2 - 1) if convention == "thesis" else (n1, n2)
    d1 = max(np.abs(fractions(o, a, own[0]) - fractions(o, b, n2)).max() for o in a)
    d2 = max(np.abs(fractions(o, a, n1) - fractions(o, b, own[1])).max() for o in b)
    return d1, d2


def arm_csv(path, rec) -> str:
    """Write an ArmRecording as the arm CSV `compare arm` reads (trial + hand/elbow/shoulder x, y, z)."""
    from studio.biomech import io

    rows = [dict(trial=t, **{f"{j}_{a}": getattr(rec, j)[k][i]
                             for j in ("hand", "elbow", "shoulder") for i, a in enumerate("xyz")})
            for k, t in enumerate(rec.trial)]
    io.write_rows_csv(path, rows)
    return str(path)
