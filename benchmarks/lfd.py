"""Speed of lfd: EM fit, single-query GMR latency, batch GMR; with scikit-learn and the gmr package
for comparison. Run: .venv/bin/python benchmarks/lfd.py

Goals (issue 4): EM fit (K=12, D=3, 15,000 samples) <= 150 ms; single GMR query (2 inputs -> 1
output, K=12) p50 <= 5 us and p99 <= 20 us. The machine's cores are shared, so fit times are
medians over repeats and latencies percentiles over many calls.
"""

from __future__ import annotations

import os
import statistics
import sys
import time
from pathlib import Path

import numpy as np

# This script is itself named lfd.py: keep its folder off the path so `import lfd` finds the package.
sys.path = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]
import lfd  # noqa: E402


def data(n=15_000, seed=0):
    rng = np.random.default_rng(seed)
    t = np.linspace(0, 6 * np.pi, n)
    return np.c_[np.sin(t), np.cos(0.5 * t), t / 10] + 0.05 * rng.standard_normal((n, 3))


def median_ms(fn, repeats):
    return timed_ms(fn, repeats)[0]


def timed_ms(fn, repeats):
    """Median wall time and median CPU time of this process, in ms. On a shared machine the CPU
    time is the figure to compare with a goal: wall time also counts waiting for a core."""
    wall, cpu = [], []
    for _ in range(repeats):
        start, start_cpu = time.perf_counter(), time.process_time()
        fn()
        wall.append(time.perf_counter() - start)
        cpu.append(time.process_time() - start_cpu)
    return 1e3 * statistics.median(wall), 1e3 * statistics.median(cpu)


def latency_us(fn, calls):
    samples = np.empty(calls, dtype=np.int64)
    for i in range(calls):
        start = time.perf_counter_ns()
        fn()
        samples[i] = time.perf_counter_ns() - start
    return np.percentile(samples, 50) / 1e3, np.percentile(samples, 99) / 1e3


def main() -> None:
    from gmr import GMM
    from sklearn.mixture import GaussianMixture

    print(f"load average {os.getloadavg()[0]:.1f} on {os.cpu_count()} cores (other work slows every figure)")
    lfd.fit_gmm(data(500), 3)  # compile / load the numba cache before timing
    print("EM fit, K=12, D=3, 15,000 samples (goal <= 150 ms); 5 noise draws of one 3-D curve")
    fits = []
    for seed in range(5):
        X = data(seed=seed)
        report = lfd.GMMEstimator(12).fit(X).report_
        times = [timed_ms(lambda: lfd.fit_gmm(X, 12), 1) for _ in range(7)]
        wall = [w for w, _ in times]
        fits.append((statistics.median(wall), min(wall), report.n_iter, statistics.median(c for _, c in times)))
        print(f"  lfd.fit_gmm  data {seed}   median {fits[-1][0]:7.1f} ms  min {fits[-1][1]:7.1f} ms  "
              f"cpu {fits[-1][3]:7.1f} ms  ({report.n_iter} iterations, avg log-lik {report.log_likelihood:.4f})")
    per_iteration = statistics.median(t / n for _, _, n, t in fits)
    worst_cpu = max(f[3] for f in fits)
    print(f"  lfd.fit_gmm  overall  median {statistics.median(f[0] for f in fits):7.1f} ms  "
          f"cpu median {statistics.median(f[3] for f in fits):7.1f} ms, worst {worst_cpu:.1f} ms "
          f"({per_iteration:.2f} ms cpu per EM iteration incl. k-means) -> goal "
          f"{'met' if worst_cpu <= 150 else 'MISSED'} on cpu time")
    X = data(seed=0)
    mixture = lfd.fit_gmm(X, 12)
    sk = GaussianMixture(12, reg_covar=1e-4, random_state=0)
    sk_ms = median_ms(lambda: sk.fit(X), 3)
    print(f"  scikit-learn data 0   median {sk_ms:7.1f} ms  ({sk.n_iter_} iterations, avg log-lik {sk.score(X):.4f})")
    gm = GMM(12, random_state=0)
    print(f"  gmr package  data 0          {median_ms(lambda: gm.from_samples(X, n_iter=30), 1):7.1f} ms  "
          "(30 iterations, fixed)")

    gmr = lfd.GMR(mixture, [0, 1], [2])
    x = np.array([0.3, -0.2])
    mean, cov = np.empty(1), np.empty((1, 1))
    for _ in range(10_000):  # warm caches
        gmr.predict(x)
    print("single GMR query, 2 inputs -> 1 output, K=12 (goal p50 <= 5 us, p99 <= 20 us)")
    p50, p99 = latency_us(lambda: gmr.predict(x), 200_000)
    verdict = "met" if p50 <= 5 and p99 <= 20 else "MISSED"
    print(f"  GMR.predict            p50 {p50:7.2f} us  p99 {p99:7.2f} us  -> goal {verdict}")
    p50, p99 = latency_us(lambda: gmr.predict_into(x, mean, cov), 200_000)
    print(f"  GMR.predict_into       p50 {p50:7.2f} us  p99 {p99:7.2f} us  (no allocation)")
    reference = GMM(12, priors=mixture.priors, means=mixture.means, covariances=mixture.covariances)
    p50, p99 = latency_us(lambda: reference.condition([0, 1], x).to_mvn(), 2_000)
    print(f"  gmr condition+to_mvn   p50 {p50:7.2f} us  p99 {p99:7.2f} us")

    queries = np.random.default_rng(1).uniform(-1, 1, (5_000, 2))
    print("batch of 5,000 GMR queries (mean and covariance)")
    wall, cpu = timed_ms(lambda: gmr.predict(queries), 21)
    print(f"  GMR.predict            {wall:8.2f} ms  (cpu {cpu:.2f} ms, {1e3 * cpu / 5000:.2f} us per query)")
    print(f"  gmr predict (mean only){median_ms(lambda: reference.predict([0, 1], queries), 5):8.2f} ms")

    positions = X[:, :3]
    impedance = lfd.ImpedanceModel.fit(mixture, positions[-1], assisted=(positions, positions),
                                       unassisted=(positions, 0.5 * positions))
    position = np.array(x.tolist() + [0.1])
    p50, p99 = latency_us(lambda: impedance.force(position), 20_000)
    print(f"impedance force, K=12    p50 {p50:7.2f} us  p99 {p99:7.2f} us  (one position, 1 kHz loop budget 1000 us)")
    seds = lfd.SEDS(mixture, np.broadcast_to(-np.eye(3), (12, 3, 3)), positions[-1])
    p50, p99 = latency_us(lambda: seds.velocity(position), 20_000)
    print(f"SEDS velocity, K=12      p50 {p50:7.2f} us  p99 {p99:7.2f} us")
    seds_on_lasa_like_shapes()


def seds_on_lasa_like_shapes(k: int = 4) -> None:
    """SEDS on the synthetic LASA-like drawings (7 per shape, starting and ending at rest at the
    origin): fit time, random starts that arrive, and how far the reproduction runs from each drawing."""
    import warnings

    from lfd.synthetic import LASA_LIKE_SHAPES, lasa_like

    print(f"SEDS on LASA-like shapes (7 drawings of 100 samples each, K={k}, 100 random starts)")
    for shape in LASA_LIKE_SHAPES:
        times, positions, velocities = lasa_like(shape, 7, samples=100)
        start = time.perf_counter()
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", lfd.ConvergenceWarning)
            fitted = lfd.SEDSEstimator(k, target=np.zeros(2)).fit(positions, velocities)
        fit_s = time.perf_counter() - start
        report = lfd.check_stability(fitted.model_, n_starts=100, seed=1)
        error = lfd.reproduction_error(fitted.model_, times, positions)
        size = np.ptp(np.vstack(positions), axis=0).max()
        print(f"  {shape:7s} fit {fit_s:5.1f} s ({fitted.report_.n_iter} SLSQP iterations)  "
              f"{report.n_converged}/100 starts arrive  reproduction error mean {error.mean() * 1e3:5.1f} mm, "
              f"worst drawing {error.max() * 1e3:5.1f} mm (shape {size * 1e3:.0f} mm across)")


if __name__ == "__main__":
    main()
