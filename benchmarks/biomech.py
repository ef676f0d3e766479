"""Speed of the Fasano-Franceschini test (studio.biomech).

Prints the statistic time for 3-D samples with n1 = n2 = 1k, 10k, 100k (fast O(N log^2 N)
method; the brute force is shown where it is affordable) and the time of a 1,000-permutation
p-value at N = n1 + n2 = 2,000 (goals: 100k in <= 5 s, 1,000 permutations in <= 1 s), the peak
memory of 10,000 and 100,000 permutations (they stream in blocks, so it stays flat), then the
ch. 7 voxel analysis with 1,000 FWER trial permutations on a 24,000-frame recording and
1,000 SPM{t} permutations over 30 + 30 gait cycles of 5,000 samples. Numba compilation is
done (or loaded from cache) first and is not counted.   Run: .venv/bin/python benchmarks/biomech.py
"""

from __future__ import annotations

import time

import numpy as np

from studio.biomech import fasano_franceschini, ff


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
    permutation_memory(rng)
    voxel_permutations(rng)
    spm_permutations(rng)


def permutation_memory(rng) -> None:
    """Peak Python memory of a permutation p-value grows with B only by a block, not by B x N."""
    import tracemalloc

    a, b = rng.normal(size=(100, 3)), rng.normal(size=(100, 3))
    for permutations in (10_000, 100_000):
        tracemalloc.start()
        t, _ = timed(lambda: fasano_franceschini(a, b, permutations=permutations, seed=1))
        peak = tracemalloc.get_traced_memory()[1]
        tracemalloc.stop()
        print(f"permutation p-value 3-D N = 200, B = {permutations:,}: {t:.2f} s, peak traced memory "
              f"{peak / 2**20:.1f} MiB (labels held: at most {ff.PERMUTATION_BLOCK:,} x N)")


def wall_painting(rng, frames_per_trial, trials=5, elbow_shift=0.0):
    """Hand sweeping a 0.3 m x 0.3 m wall, elbow and shoulder following (as the tests' data)."""
    from studio.biomech.arm import ArmRecording

    n = frames_per_trial * trials
    hand = np.column_stack([rng.uniform(0, 0.3, n), 0.45 + 0.003 * rng.standard_normal(n),
                            1.0 + rng.uniform(0, 0.3, n)])
    shoulder = np.array([0.1, 0.0, 1.4]) + 0.01 * rng.standard_normal((n, 3))
    elbow = 0.5 * (hand + shoulder) + [0.08 + elbow_shift, 0.0, -0.12] \
        + 0.012 * rng.standard_normal((n, 3))
    return ArmRecording(hand, elbow, shoulder, np.repeat(np.arange(trials), frames_per_trial))


def voxel_permutations(rng) -> None:
    from studio.biomech import arm

    real, robot = wall_painting(rng, 2400), wall_painting(rng, 2400, elbow_shift=0.01)
    arm.voxel_analysis(real.take(slice(0, 400)), robot.take(slice(0, 400)), voxel=0.05,
                       permutations=2, correction="fwer", seed=0)
    t_tables, va = timed(lambda: arm.voxel_analysis(real, robot))
    t_perm, va = timed(lambda: arm.voxel_analysis(real, robot, permutations=1_000,
                                                  correction="fwer", seed=0))
    print(f"voxel analysis 24,000 frames, 25 mm, {len(va.measurable)} measurable clusters: "
          f"tables {t_tables:.2f} s, 1,000 FWER trial permutations {t_perm:.2f} s")


def spm_permutations(rng) -> None:
    from scipy.ndimage import gaussian_filter1d

    from studio.biomech import stats

    a = 0.05 + 0.01 * gaussian_filter1d(rng.standard_normal((30, 5000)), 200, axis=1)
    b = 0.05 + 0.01 * gaussian_filter1d(rng.standard_normal((30, 5000)), 200, axis=1)
    t_spm, r = timed(lambda: stats.spm_two_sample(a, b, permutations=1_000, seed=0))
    print(f"SPM{{t}} 30 + 30 curves x 5,000 samples, 1,000 permutations: {t_spm:.2f} s "
          f"(critical |t| = {r.critical:.3f})")


if __name__ == "__main__":
    main()
