"""Metrics and rewards of `somgen.evaluate` on hand-computed maps, plus a property test against a
plain per-cell reference implementation."""
from __future__ import annotations

import numpy as np
import pytest
from hypothesis import given, settings, strategies as st
from hypothesis.extra.numpy import arrays

from somgen.evaluation.metrics import (COUNTS, EPS, METRICS, ChangeTruth, change_metrics, change_metrics_batch,
                                     metrics_from_counts)
from somgen.evaluation.rewards import (CoverageReward, DifferenceReward, correct_cells, coverage_reward,
                                     difference_reward)


def maps(*rows: str) -> np.ndarray:
    """A bool map from strings: '#' occupied/True, '.' free/False."""
    return np.array([[c == "#" for c in r] for r in rows])


# M0 (outdated) vs M* (truth) on a 4 x 6 grid; E excludes the last column.
M0 = maps("##....",
          "##....",
          "......",
          "...###")
GT = maps("......",    # removal: 4 cells (rows 0-1, cols 0-1)
          "....##",    # addition: cell (1,4); (1,5) is outside E
          "..##..",    # addition: 2 cells
          "...###")    # unchanged obstacle; (3,5) outside E
E = maps("#####.", "#####.", "#####.", "#####.")
# |A_gt| = 3 ((1,4), (2,2), (2,3)); |R_gt| = 4


def test_ground_truth_counts():
    c = change_metrics(GT, M0, M0, E)
    assert (c["added_gt"], c["removed_gt"], c["explorable"]) == (3, 4, 20)


def test_prediction_equal_to_truth_scores_one():
    m = change_metrics(GT, M0, GT, E)
    for k in ("acc", "iou_plus", "iou_minus", "iou", "macc", "miou_plus", "miou_minus", "miou", "seen"):
        assert m[k] == pytest.approx(1.0, abs=1e-7), k


def test_prediction_equal_to_outdated_map_scores_zero():
    m = change_metrics(GT, M0, M0, E)
    assert all(m[k] == 0.0 for k in METRICS if not k.startswith("seen"))
    assert m["i_plus"] == m["i_minus"] == 0


def test_only_the_additions():
    pred = M0 | GT  # every addition found, nothing removed
    m = change_metrics(GT, M0, pred, E)
    assert m["iou_minus"] == 0.0
    assert m["iou_plus"] == pytest.approx(1.0)
    assert m["iou"] == pytest.approx(3 / 7)  # (3 + 0) / (3 + 4)
    assert m["acc"] == pytest.approx(3 / 7)
    half = M0.copy()
    half[2, 2] = True  # one addition found
    half[0, 3] = True  # one false addition
    m = change_metrics(GT, M0, half, E)
    assert (m["i_plus"], m["u_plus"]) == (1, 4)
    assert m["iou_plus"] == pytest.approx(1 / 4)
    assert m["acc"] == pytest.approx(1 / 7)


def test_cells_outside_explorable_never_count():
    pred = GT.copy()
    pred[:, 5] = ~pred[:, 5]  # flip everything outside E
    assert change_metrics(GT, M0, pred, E) == change_metrics(GT, M0, GT, E)
    gt2 = GT.copy()
    gt2[0, 5] = True  # a ground-truth change outside E
    assert change_metrics(gt2, M0, M0, E)["added_gt"] == 3


def test_m_metrics_ignore_unseen_cells():
    seen = maps("######", "######", "......", "......")  # sees the removals and (1,4), not row 2
    pred = M0.copy()
    pred[0:2, 0:2] = False  # all removals found
    pred[1, 4] = True       # one of the additions found
    pred[3, 0] = True       # a false addition, unseen
    m = change_metrics(GT, M0, pred, E, seen)
    assert m["seen"] == pytest.approx(10 / 20)
    assert m["macc"] == pytest.approx(1.0)  # every change in the seen area found
    assert m["miou"] == pytest.approx(1.0)
    assert (m["m_added_gt"], m["m_removed_gt"]) == (1, 4)
    assert m["acc"] == pytest.approx(5 / 7)
    assert m["iou"] == pytest.approx(5 / 8)  # U = U+ (3 + 1 false) + U- 4


def test_no_change_episode_scores_zero_not_nan():
    m = change_metrics(M0, M0, M0, E)
    assert all(m[k] == 0.0 for k in METRICS if not k.startswith("seen"))
    m = change_metrics(M0, M0, ~M0, E, np.zeros_like(E))
    assert all(np.isfinite(m[k]) and m[k] == 0.0 for k in METRICS)
    empty = change_metrics(GT, M0, GT, np.zeros_like(E))
    assert all(m == 0.0 for k, m in empty.items() if k in METRICS)


def test_probabilities_are_binarised_at_half():
    prob = np.where(GT, 0.51, 0.5).astype(np.float32)  # 0.5 is free: B(p) = p > 0.5
    assert change_metrics(GT, M0, prob, E) == change_metrics(GT, M0, GT, E)
    m0_prob = np.where(M0, 1.0, 0.2)
    assert change_metrics(GT.astype(float), m0_prob, GT, E.astype(np.float32)) == change_metrics(GT, M0, GT, E)


def test_batched_form_matches_single_maps():
    preds = np.stack([M0, GT, M0 | GT])
    seens = np.stack([E, E, maps("######", "######", "......", "......")])
    b = change_metrics_batch(GT, M0, preds, E, seens)
    for k in range(3):
        single = change_metrics(GT, M0, preds[k], E, seens[k])
        for name in METRICS + COUNTS:
            assert b[name][k] == pytest.approx(single[name]), name


# ---------------------------------------------------------------------------------------------- reference
def reference(gt, m0, pred, e, seen):
    """Per-cell Python transcription of DESIGN.md, for the property test only."""
    h, w = gt.shape
    out = {}
    for prefix, use_seen in (("", False), ("m", True)):
        ip = up = im = um = a_gt = r_gt = 0
        for i in range(h):
            for j in range(w):
                if not e[i][j] or (use_seen and not seen[i][j]):
                    continue
                dg = int(gt[i][j] > 0.5) - int(m0[i][j] > 0.5)
                dp = int(pred[i][j] > 0.5) - int(m0[i][j] > 0.5)
                a_gt += dg == 1
                r_gt += dg == -1
                ip += dg == 1 and dp == 1
                up += dg == 1 or dp == 1
                im += dg == -1 and dp == -1
                um += dg == -1 or dp == -1
        out[prefix + "acc"] = (ip + im) / (a_gt + r_gt + EPS)
        out[prefix + "iou_plus"] = ip / (up + EPS)
        out[prefix + "iou_minus"] = im / (um + EPS)
        out[prefix + "iou"] = (ip + im) / (up + um + EPS)
    n_e = sum(1 for i in range(h) for j in range(w) if e[i][j])
    out["seen"] = sum(1 for i in range(h) for j in range(w) if e[i][j] and seen[i][j]) / n_e if n_e else 0.0
    out["seen_explorable"] = out["seen"]  # no navigable mask given: N = E
    out["correct"] = sum(1 for i in range(h) for j in range(w) if e[i][j] and (pred[i][j] > 0.5) == (gt[i][j] > 0.5))
    return out


shapes = st.tuples(st.integers(1, 7), st.integers(1, 7))
probs = st.floats(0.0, 1.0, width=32).map(lambda v: v if abs(v - 0.5) > 1e-6 else 0.5)


@st.composite
def episode(draw, k=0):
    shape = draw(shapes)
    gt = draw(arrays(np.float32, shape, elements=probs))
    m0 = draw(arrays(np.float32, shape, elements=probs))
    e = draw(arrays(np.bool_, shape))
    full = (k,) + shape if k else shape
    pred = draw(arrays(np.float32, full, elements=probs))
    seen = draw(arrays(np.bool_, full))
    return gt, m0, pred, e, seen


@settings(max_examples=150, deadline=None)
@given(episode())
def test_vectorised_metrics_match_reference(ep):
    gt, m0, pred, e, seen = ep
    got = change_metrics(gt, m0, pred, e, seen)
    ref = reference(gt, m0, pred, e, seen)
    for k in METRICS:
        assert got[k] == pytest.approx(ref[k], rel=1e-12, abs=1e-12), k
    assert got["correct"] == ref["correct"]


@settings(max_examples=60, deadline=None)
@given(st.integers(1, 4).flatmap(lambda k: episode(k)))
def test_batched_metrics_match_reference(ep):
    gt, m0, preds, e, seens = ep
    got = change_metrics_batch(gt, m0, preds, e, seens)
    for k in range(preds.shape[0]):
        ref = reference(gt, m0, preds[k], e, seens[k])
        for name in METRICS:
            assert got[name][k] == pytest.approx(ref[name], rel=1e-12, abs=1e-12), (k, name)


def test_batched_form_is_chunked_without_changing_results(monkeypatch):
    import somgen.evaluation.metrics as metrics

    rng = np.random.default_rng(3)
    gt, m0, e = rng.random((9, 11)), rng.random((9, 11)), rng.random((9, 11)) > 0.3
    preds, seens = rng.random((5, 9, 11)), rng.random((5, 9, 11)) > 0.5
    whole = change_metrics_batch(gt, m0, preds, e, seens)
    monkeypatch.setattr(metrics, "_CHUNK_CELLS", 50)  # two snapshots per bincount call
    chunked = change_metrics_batch(gt, m0, preds, e, seens)
    for k in METRICS + COUNTS:
        np.testing.assert_array_equal(whole[k], chunked[k])


def test_pooled_metrics_from_summed_counts():
    a = change_metrics(GT, M0, GT, E)
    b = change_metrics(GT, M0, M0, E)
    pooled = metrics_from_counts({k: a[k] + b[k] for k in COUNTS})
    assert pooled["acc"] == pytest.approx(7 / 14)


def test_truth_rejects_mismatched_shapes():
    with pytest.raises(ValueError):
        ChangeTruth.from_maps(GT, M0[:, :5], E)
    with pytest.raises(ValueError):
        ChangeTruth.from_maps(GT, M0, E).counts(GT[:3])


# ---------------------------------------------------------------------------------------------- rewards
def test_difference_reward_counts_agreeing_cells_in_explorable():
    m1 = M0.copy()
    m1[0, 0] = False   # a removal found: +1
    m1[2, 0] = True    # a false obstacle: -1
    m1[0, 5] = True    # outside E: 0
    m1[1, 4] = True    # an addition found: +1
    assert difference_reward(M0, m1, GT, E) == 1
    assert difference_reward(m1, M0, GT, E) == -1
    assert correct_cells(GT, GT, E) == 20
    assert correct_cells(M0, GT, E) == 20 - 7
    assert difference_reward(M0, GT, GT) == 8  # without E every cell counts: the 7 changes in E and (1, 5)


def test_difference_reward_telescopes():
    rng = np.random.default_rng(0)
    gt, e = rng.random((12, 10)), rng.random((12, 10)) > 0.2
    seq = [rng.random((12, 10)) for _ in range(8)]
    r = DifferenceReward(gt, e)
    r.reset(seq[0])
    total = sum(r(m) for m in seq[1:])
    assert total == correct_cells(seq[-1], gt, e) - correct_cells(seq[0], gt, e)
    assert [difference_reward(a, b, gt, e) for a, b in zip(seq, seq[1:])] == [
        int(correct_cells(b, gt, e)) - int(correct_cells(a, gt, e)) for a, b in zip(seq, seq[1:])]
    with pytest.raises(RuntimeError):
        DifferenceReward(gt, e)(seq[0])


def test_coverage_reward_is_new_seen_explorable_area():
    s0 = np.zeros((4, 6), bool)
    s1 = s0.copy()
    s1[0, :] = True  # 5 explorable cells + 1 outside E
    assert coverage_reward(s0, s1, E) == 5
    assert coverage_reward(s0, s1, E, cell_area=0.05 ** 2) == pytest.approx(5 * 0.0025)
    assert coverage_reward(s0, s1) == 6
    c = CoverageReward(E, cell_area=0.0025)
    c.reset()
    s2 = s1.copy()
    s2[1, :2] = True
    assert c(s1) == pytest.approx(5 * 0.0025)
    assert c(s2) == pytest.approx(2 * 0.0025)
    assert c(s2) == 0.0


def test_one_map_histogram_equals_the_batched_count():
    """The single-map path (a uint8 histogram) counts exactly what the batched bincount path counts."""
    rng = np.random.default_rng(11)
    gt, m0, pred, seen = (rng.random((4, 37, 53)) < np.array([0.3, 0.3, 0.4, 0.6])[:, None, None])
    e = rng.random((37, 53)) < 0.8
    truth = ChangeTruth.from_maps(gt, m0, e)
    one = truth.histogram(pred, seen)
    both = truth.histogram(np.stack([pred, ~pred]), np.stack([seen, seen]))
    np.testing.assert_array_equal(one, both[0])
    assert one.dtype == np.int64 and one.sum() == e.sum()
