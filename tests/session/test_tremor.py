"""The virtual hand's tremor (`studio.session.humans.Tremor`): its RMS is the one asked for and its
power sits in its band (scipy's Welch estimate), and a hand without one is unchanged."""
import numpy as np
from scipy import signal

from studio.session.humans import Abilities, Hand, Tremor


def test_tremor_rms_and_band():
    tremor = Tremor(0.8, (8.0, 12.0), seed=3)
    y = np.array([tremor.step(0.001) for _ in range(40000)])[2000:]
    np.testing.assert_allclose(y.std(axis=0), 0.8, rtol=0.08)
    f, p = signal.welch(y[:, 0], fs=1000.0, nperseg=4096)
    assert 8.0 <= f[np.argmax(p)] <= 12.0
    band = (f >= 6.0) & (f <= 14.0)
    assert p[band].sum() > 0.7 * p.sum()


def test_a_hand_with_tremor_keeps_its_other_noise():
    plain = Hand(Abilities(noise_n=0.5), seed=5)
    shaky = Hand(Abilities(noise_n=0.5, tremor_n=0.8), seed=5)
    x, v, ref = np.zeros(3), np.zeros(3), np.array([0.01, 0.0, 0.0])
    a = np.array([plain.step(0.001, x, v, ref, v) for _ in range(3000)])
    b = np.array([shaky.step(0.001, x, v, ref, v) for _ in range(3000)])
    difference = b - a
    assert 0.5 < difference[500:].std() < 1.2  # the tremor, and nothing else, is what differs
