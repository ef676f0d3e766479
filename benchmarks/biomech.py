"""Speed of the Fasano-Franceschini test (studio.biomech).

Prints the statistic time for 3-D samples with n1 = n2 = 1k, 10k, 100k (fast O(N log^2 N)
method; the brute force is shown where it is affordable) and the time of a 1,000-permutation
p-value at N = n1 + n2 = 2,000. Numba compilation is done (or loaded from cache) first and is
not counted.   Run: .venv/bin/python benchmarks/biomech.py
"""

from __future__ import annotations

import time

import numpy as np

from studio.biomech import fasano_franceschini


def timed(fn, repeat=1):
    best = float("inf")
    for _ in range(repeat):
        t = time.perf_counter()
        out = fn()
        best = min(best, time.perf_counter() - t)
    return best, out


def main() -> None:
    rng = np.random.default_rng(0)
    warm = rng.normal(size=(100, 3))
    fasano_franceschini(warm, warm + 0.1, method="fast", permutations=2)
    fasano_franceschini(warm, warm + 0.1, method="brute")
    for n in (1_000, 10_000, 100_000):
        a, b = rng.normal(size=(n, 3)), rng.normal(0.01, 1, size=(n, 3))
        t_fast, r = timed(lambda: fasano_franceschini(a, b, method="fast"),
                          repeat=3 if n < 100_000 else 1)
        line = f"statistic 3-D n1 = n2 = {n:>7,}: fast {t_fast:8.3f} s (T = {r.statistic})"
        if n <= 10_000:
            t_brute, rb = timed(lambda: fasano_franceschini(a, b, method="brute"))
            assert rb.statistic == r.statistic
            line += f", brute {t_brute:8.3f} s"
        print(line)
    a, b = rng.normal(size=(1_000, 3)), rng.normal(0.05, 1, size=(1_000, 3))
    t_perm, r = timed(lambda: fasano_franceschini(a, b, permutations=1_000, seed=1))
    print(f"permutation p-value 3-D N = 2,000, B = 1,000: {t_perm:.3f} s (p = {r.p_value:.4f})")
    t_perm, r = timed(lambda: fasano_franceschini(a[:, :2], b[:, :2], permutations=1_000, seed=1))
    print(f"permutation p-value 2-D N = 2,000, B = 1,000: {t_perm:.3f} s (p = {r.p_value:.4f})")


if __name__ == "__main__":
    main()
