"""Cyclic and single-view loop retrieval (rigor.method.loops.retrieval): blocked search against brute force,
shifts, gap, NMS, non-finite pairs, candidate JSON."""
import numpy as np
import pytest
from descriptor_helpers import random_desc, revisit, unit  # noqa: F401  (tests/descriptor_helpers.py)

from rigor.config.stages import RetrievalConfig
from rigor.errors import RigorError
from rigor.method.loops.retrieval import LoopCandidate, capture_nms, cyclic_candidates, retrieve, single_view_candidates


def brute_force(desc, cfg):
    out = []
    P = len(desc)
    for t in range(P):
        for s in range(t + cfg.min_gap_panoramas + 1, P):
            M = desc[t] @ desc[s].T
            if not np.isfinite(M).all():
                continue
            diags = [np.array([M[v, (v + q) % 4] for v in range(4)]) for q in range(4)]
            q = max(range(4), key=lambda q: (diags[q].mean(), np.median(diags[q])))
            m = diags[q]
            if m.mean() > cfg.mean_threshold and (m >= cfg.min_view_score).sum() >= cfg.min_support_views:
                out.append((t, s, q, int(np.argmax(m))))
    return out


def test_blocked_search_matches_brute_force():
    P = 40
    desc = random_desc(P, D=8)  # low dimension: many moderately similar pairs
    cfg = RetrievalConfig(min_gap_panoramas=5, mean_threshold=0.1, min_view_score=-0.2, min_support_views=3,
                          nms_panoramas=0, block_rows=16)
    got = cyclic_candidates(desc, cfg)
    want = brute_force(desc, cfg)
    assert len(want) > 10
    assert sorted((c.pano_a, c.pano_b, c.shift, c.view_a) for c in got) == sorted(want)
    assert all(c.view_b == (c.view_a + c.shift) % 4 for c in got)
    scores = [c.score for c in got]
    assert scores == sorted(scores, reverse=True)
    # the block size does not change the answer
    other = cyclic_candidates(desc, cfg.model_copy(update={"block_rows": 1024}))
    assert [(c.pano_a, c.pano_b, c.shift) for c in other] == [(c.pano_a, c.pano_b, c.shift) for c in got]
    assert np.allclose([c.score for c in other], scores, atol=1e-6)
    assert cyclic_candidates(desc, cfg) == got  # same config, same bytes
    for c in got:  # the diagonal's values, taken again from the pair's block for the kept pairs
        M = desc[c.pano_a] @ desc[c.pano_b].T
        np.testing.assert_allclose(c.view_scores, [M[v, (v + c.shift) % 4] for v in range(4)], atol=1e-6)
        assert c.score == pytest.approx(np.mean(c.view_scores), abs=1e-6)


def test_opposite_heading_found_with_shift_two():
    desc = revisit(random_desc(120, D=64), 3, 100, q=2)
    cands = cyclic_candidates(desc, RetrievalConfig())
    assert [(c.pano_a, c.pano_b, c.shift) for c in cands] == [(3, 100, 2)]
    c = cands[0]
    assert c.view_b == (c.view_a + 2) % 4 and c.view_scores[c.view_a] == max(c.view_scores)
    assert c.score == pytest.approx(np.mean(c.view_scores), abs=1e-6) and c.score > 0.9
    assert c.global_view_a == 4 * 3 + c.view_a


def test_gap_is_strict():
    desc = revisit(random_desc(120, D=64), 10, 90, q=0)
    assert cyclic_candidates(desc, RetrievalConfig(min_gap_panoramas=80)) == []
    assert len(cyclic_candidates(desc, RetrievalConfig(min_gap_panoramas=79))) == 1


def test_one_matching_view_is_not_a_cyclic_loop_but_is_a_single_view_loop():
    desc = random_desc(120, D=64)
    desc[100, 1] = desc[5, 0]  # one look-alike view only
    assert cyclic_candidates(desc, RetrievalConfig()) == []
    sv = single_view_candidates(desc.reshape(-1, 64), RetrievalConfig())
    assert [(c.pano_a, c.view_a, c.pano_b, c.view_b) for c in sv] == [(5, 0, 100, 1)]
    assert sv[0].mode == "single_view" and sv[0].score == pytest.approx(1.0, abs=1e-5)


def test_non_finite_pairs_are_skipped():
    desc = revisit(random_desc(120, D=64), 3, 100, q=1)
    desc[100, 2, 0] = np.nan
    assert cyclic_candidates(desc, RetrievalConfig()) == []


def test_nms_keeps_the_strongest_of_nearby_pairs():
    desc = random_desc(200, D=64)
    for k, noise in enumerate([0.3, 0.05, 0.2]):
        revisit(desc, 10 + 5 * k, 120 + 5 * k, q=0, noise=noise, seed=k)
    revisit(desc, 10, 180, q=3, noise=0.1, seed=9)  # far in pano_b: survives
    cands = cyclic_candidates(desc, RetrievalConfig())
    assert [(c.pano_a, c.pano_b) for c in cands] == [(15, 125), (10, 180)]
    # radius semantics: |d| <= r on both endpoints suppresses
    mk = lambda a, b, s: LoopCandidate(a, b, 0, 0, 0, s, (s,) * 4, "cyclic")
    assert len(capture_nms([mk(0, 100, 0.9), mk(25, 125, 0.8)], 25)) == 1
    assert len(capture_nms([mk(0, 100, 0.9), mk(26, 125, 0.8)], 25)) == 2


def test_candidate_json_round_trip():
    c = LoopCandidate(1, 200, 2, 3, 1, 0.75, (0.7, 0.8, 0.75, 0.75), "cyclic")
    assert LoopCandidate.from_json(c.to_json()) == c


def test_single_view_gap_dedupe_and_image_nms():
    desc = random_desc(100, D=64).reshape(-1, 64)
    desc[300] = desc[10]
    desc[301] = unit(desc[10] + 0.01)  # near-duplicate neighbour, suppressed by image NMS
    desc[20] = unit(desc[25] + 0.01)  # similar but too close in index
    cands = single_view_candidates(desc, RetrievalConfig())
    pairs = [(c.global_view_a, c.global_view_b) for c in cands]
    assert pairs == [(10, 300)]
    # a pair whose images repeat in the top-k of both ends appears once
    assert len(set(pairs)) == len(pairs)


def test_retrieve_dispatch_and_bad_shape():
    desc = revisit(random_desc(120, D=64), 3, 100, q=2)
    assert retrieve(desc, RetrievalConfig(mode="none")) == []
    assert retrieve(desc, RetrievalConfig(mode="cyclic"))[0].pano_b == 100
    with pytest.raises(RigorError):
        cyclic_candidates(desc.reshape(-1, 64), RetrievalConfig())


def _nms_brute(a, b, order, radius):
    kept = []
    for i in order:
        if not any(abs(a[k] - a[i]) <= radius and abs(b[k] - b[i]) <= radius for k in kept):
            kept.append(i)
    return kept


@pytest.mark.parametrize("radius", [0, 1, 25])
def test_grid_nms_equals_the_pairwise_test_on_dense_pairs(radius):
    from rigor.method.loops.retrieval import nms_order

    rng = np.random.default_rng(radius)
    a = rng.integers(0, 300, 4000)
    b = rng.integers(0, 300, 4000)          # dense: many pairs within a radius, on cell borders too
    order = rng.permutation(4000)
    got = nms_order(a, b, order, radius)
    assert got == _nms_brute(a, b, order.tolist(), radius)
    assert len(got) < 4000 if radius else len(got) == len(set(zip(a.tolist(), b.tolist())))


def test_budget_keeps_the_best_per_window_of_later_panoramas():
    from rigor.method.loops.retrieval import budget

    mk = lambda a, b, s: LoopCandidate(a, b, 0, 0, 0, s, (s,) * 4, "cyclic")
    best_first = [mk(0, 100, 0.9), mk(30, 110, 0.85), mk(60, 120, 0.8), mk(5, 124, 0.75), mk(7, 125, 0.7),
                  mk(9, 149, 0.65), mk(11, 150, 0.6)]
    # windows of 25: 100-124 holds four candidates (the best two kept), 125-149 two, 150-174 one
    kept = budget(best_first, 2, 25)
    assert [(c.pano_a, c.pano_b) for c in kept] == [(0, 100), (30, 110), (7, 125), (9, 149), (11, 150)]
    assert budget(best_first, 1, 25) == [best_first[0], best_first[4], best_first[6]]
    assert budget(best_first, None, 25) == best_first
    assert budget(best_first, 2, 1000) == best_first[:2]


def test_retrieve_applies_the_budget_after_the_nms():
    desc = random_desc(320, D=64)
    for k, (a, noise) in enumerate([(10, 0.05), (60, 0.1), (110, 0.15)]):  # three passes seen from 250
        revisit(desc, a, 250 + k, q=0, noise=noise, seed=k)
    unbounded = retrieve(desc, RetrievalConfig(max_per_window=None))
    assert [(c.pano_a, c.pano_b) for c in unbounded] == [(10, 250), (60, 251), (110, 252)]
    assert retrieve(desc, RetrievalConfig()) == unbounded[:2]  # default: 2 per 25 panoramas
    assert retrieve(desc, RetrievalConfig(max_per_window=2, window_panoramas=1)) == unbounded


def test_score_bands_give_the_same_candidates_in_bounded_memory(monkeypatch):
    """More passing pairs than ``max_pairs_in_memory``: the search runs once per score band, best first, and
    the NMS goes on across bands; the candidates are those of one pass, bit for bit. Bands never split equal
    scores, and every band but a single bin's holds at most the bound."""
    import rigor.method.loops.retrieval as R

    desc = random_desc(60, D=8)
    cfg = RetrievalConfig(min_gap_panoramas=5, mean_threshold=0.1, min_view_score=-0.2, min_support_views=3,
                          nms_panoramas=2, block_rows=32)
    one_pass = cyclic_candidates(desc, cfg)
    sizes = []
    real = R._nms_band
    monkeypatch.setattr(R, "_nms_band", lambda nms, cols: sizes.append(sum(len(c[0]) for c in cols))
                        or real(nms, cols))
    assert cyclic_candidates(desc, cfg) == one_pass and len(sizes) == 1
    n_pairs = sizes[0]
    assert n_pairs > 300 and len(one_pass) > 20  # many pairs, many suppressed, many kept
    for cap in (1, 37, n_pairs // 3):
        sizes.clear()
        assert cyclic_candidates(desc, cfg.model_copy(update={"max_pairs_in_memory": cap})) == one_pass
        assert sum(sizes) == n_pairs and len(sizes) > 1
        assert max(sizes) <= max(cap, 1) or cap == 1
    # ties: equal scores fall in one bin; a higher bin holds higher scores only
    mean = np.array([0.5, 0.5, 0.50000006, 0.9, 1.0000001], np.float32)
    bins = R._score_bin(mean, 0.1)
    assert bins[0] == bins[1] and list(bins) == sorted(bins) and bins[-1] == R.SCORE_BINS - 1
    hist = np.zeros(R.SCORE_BINS, np.int64)
    hist[[3, 9, 10, 400, 60000]] = [5, 2, 2, 9, 1]
    bands = R._bands(hist, 4)
    assert bands[0][1] == R.SCORE_BINS and bands[-1][0] == 0
    assert all(a[0] == b[1] for a, b in zip(bands, bands[1:]))  # contiguous, from the top down
    assert [int(hist[lo:hi].sum()) for lo, hi in bands] == [1, 9, 4, 5]
