"""The ch. 7 arm pipeline on synthetic recordings with known answers."""

import numpy as np
import pytest

from studio.biomech import arm, fasano_franceschini
from studio.biomech.arm import ArmRecording
from biomech_synthetic import arm_recording


@pytest.fixture(scope="module")
def recordings():
    rng = np.random.default_rng(1)
    return arm_recording(rng), arm_recording(rng), arm_recording(rng, elbow_shift=0.03)


def test_same_distribution_is_mostly_similar(recordings):
    real, same, _ = recordings
    whole = arm.whole_dataset_test(real, same)
    assert whole["h2e"]["similar"] and whole["e2s"]["similar"]
    assert whole["n_robot"] == 1000 and whole["n_real"] == 1000
    va = arm.voxel_analysis(real, same)
    assert len(va.measurable) >= 20
    assert va.percent_similar("h2e") > 70 and va.percent_similar("e2s") > 70


def test_shifted_elbow_is_mostly_different(recordings):
    real, _, shifted = recordings
    whole = arm.whole_dataset_test(real, shifted)
    assert not whole["h2e"]["similar"] and not whole["e2s"]["similar"]
    va = arm.voxel_analysis(real, shifted)
    assert va.percent_similar("h2e") < 30 and va.percent_similar("e2s") < 30


def test_downsampling_takes_the_same_number_per_trial(recordings):
    real = recordings[0]
    idx = arm.downsample_per_trial(real, 1000)
    assert len(idx) == 1000
    assert all(np.sum(real.trial[idx] == t) == 200 for t in range(5))


def test_nearest_neighbour_match_finds_exact_copies(recordings):
    real = recordings[0]
    q = real.hand[[5, 77, 1500]] + 1e-6
    np.testing.assert_array_equal(arm.nearest_neighbour_match(real.hand, q), [5, 77, 1500])


def _cluster(rng, n, centre, unique=None):
    """n frames around `centre`; with `unique`, the hand stays put and the elbow cycles
    through `unique` positions, so H2E has that many unique rows."""
    hand = centre + rng.uniform(-0.005, 0.005, (n, 3))
    noise = 0.01 * rng.standard_normal((n, 3))
    if unique is not None:
        hand = np.tile(centre, (n, 1))
        noise = noise[np.arange(n) % unique]
    elbow = hand - [0.2, 0.0, 0.2] + noise
    shoulder = elbow - [0.3, 0.0, -0.2] + 0.01 * rng.standard_normal((n, 3))
    return ArmRecording(hand, elbow, shoulder, np.zeros(n, dtype=int))


def test_cluster_rules():
    rng = np.random.default_rng(2)
    c = np.array([0.5, 0.5, 0.5])
    # 19 robot points: not measurable; 20: measurable
    for n, expected in ((19, False), (20, True)):
        va = arm.voxel_analysis(_cluster(rng, 40, c), _cluster(rng, n, c), voxel=0.05)
        assert [v.measurable for v in va.voxels] == [expected]
        assert (va.voxels[0].n_robot, va.voxels[0].n_real) == (n, 40)
    # 4 unique displacement rows in one set: not measurable
    va = arm.voxel_analysis(_cluster(rng, 40, c), _cluster(rng, 30, c, unique=4), voxel=0.05)
    assert not va.voxels[0].measurable and va.voxels[0].results["h2e"]["similar"] is False
    # more than 2000 points: the 2000 nearest the centre are kept
    va = arm.voxel_analysis(_cluster(rng, 1500, c), _cluster(rng, 1500, c), voxel=0.05)
    assert va.voxels[0].n_robot + va.voxels[0].n_real == 2000


def test_permutation_corrections(recordings):
    real, _, shifted = recordings
    kw = dict(voxel=0.05, permutations=19, seed=0)
    raw = arm.voxel_analysis(real, shifted, **kw)
    fwer = arm.voxel_analysis(real, shifted, correction="fwer", **kw)
    fdr = arm.voxel_analysis(real, shifted, correction="fdr", **kw)
    for w in arm.DISPLACEMENTS:
        p = np.array([v.results[w]["p_value"] for v in raw.measurable])
        pf = np.array([v.results[w]["p_adjusted"] for v in fwer.measurable])
        pq = np.array([v.results[w]["p_adjusted"] for v in fdr.measurable])
        assert np.all(pf >= p - 1e-15) and np.all(pq >= p - 1e-15)
        assert np.all(p == pytest.approx(1 / 20))  # every trial relabelling is beaten
        assert raw.percent_similar(w) == 0


def test_bad_recordings_are_rejected():
    with pytest.raises(ValueError, match=r"elbow: has 3 rows, expected 4"):
        ArmRecording(np.zeros((4, 3)), np.zeros((3, 3)), np.zeros((4, 3)), np.zeros(4))
    rec = ArmRecording(np.zeros((4, 3)), np.zeros((4, 3)), np.zeros((4, 3)), np.zeros(4))
    with pytest.raises(ValueError, match="voxel"):
        arm.voxel_analysis(rec, rec, voxel=0)
    with pytest.raises(ValueError, match="correction"):
        arm.voxel_analysis(rec, rec, correction="bonferroni")


@pytest.mark.parametrize("permute_by", ["trial", "frame"])
def test_voxel_permutation_p_values_equal_a_direct_replay(recordings, permute_by):
    """Replay the seeded block relabellings and score each voxel with the public test itself:
    per-voxel p-values and the max-statistic FWER must match exactly."""
    real, same = recordings[0].take(slice(0, 1200)), recordings[1].take(slice(0, 1200))
    B, seed = 12, 5
    va = arm.voxel_analysis(real, same, voxel=0.05, permutations=B, seed=seed,
                            permute_by=permute_by, correction="fwer")
    measured = va.measurable
    assert len(measured) >= 3
    hand = np.vstack([same.hand, real.hand])
    is_robot = np.arange(len(hand)) < len(same)
    blocks = arm._blocks(same, real, permute_by)
    rng = np.random.default_rng(seed)
    n_blocks, n_robot_blocks = blocks.max() + 1, len(np.unique(blocks[is_robot]))
    chosen = [np.isin(np.arange(n_blocks), rng.permutation(n_blocks)[:n_robot_blocks])
              for _ in range(B)]
    lo, shape = arm.voxel_grid(hand, 0.05)
    ijk = np.clip(np.round((hand - lo) / 0.05).astype(int), 0, shape - 1)
    for w in arm.DISPLACEMENTS:
        disp = np.vstack([same.displacement(w), real.displacement(w)])
        null = np.full((B, len(measured)), np.nan)
        for m, v in enumerate(measured):
            idx = np.flatnonzero(np.all(ijk == v.index, axis=1))
            for b in range(B):
                lab = chosen[b][blocks[idx]]
                if 2 <= lab.sum() <= len(idx) - 2:
                    null[b, m] = fasano_franceschini(disp[idx][lab], disp[idx][~lab],
                                                     convention="thesis").Zn
        observed = np.array([v.results[w]["Zn"] for v in measured])
        p = (1 + np.sum(null >= observed - 1e-12, axis=0)) / (1 + B)
        fwer = (1 + np.sum(np.nanmax(null, axis=1)[:, None] >= observed - 1e-12, axis=0)) / (1 + B)
        assert [v.results[w]["p_value"] for v in measured] == pytest.approx(p, abs=1e-15)
        assert [v.results[w]["p_adjusted"] for v in measured] == pytest.approx(fwer, abs=1e-15)


def test_fdr_adjustment_is_benjamini_hochberg_of_the_raw_p_values(recordings):
    real, _, shifted = recordings
    kw = dict(voxel=0.05, permutations=19, seed=0, permute_by="frame")
    raw = arm.voxel_analysis(real, shifted, **kw)
    fdr = arm.voxel_analysis(real, shifted, correction="fdr", **kw)
    for w in arm.DISPLACEMENTS:
        p = np.array([v.results[w]["p_value"] for v in raw.measurable])
        order = np.argsort(p)
        m = len(p)
        stepped = np.minimum.accumulate((p[order] * m / np.arange(1, m + 1))[::-1])[::-1]
        expected = np.empty(m)
        expected[order] = np.minimum(stepped, 1)
        got = [v.results[w]["p_adjusted"] for v in fdr.measurable]
        assert got == pytest.approx(expected, abs=1e-12)
