"""Candidate -> block pairs and joint windows, and per-block-pair dedupe."""
import random

from rigor.config.stages import VerifyConfig
from rigor.method.blocks import make_blocks, owner_of_view
from rigor.method.loops.jobs import loop_jobs, window_in_block
from rigor.method.loops.retrieval import LoopCandidate


def cand(pa, pb, score, va=0, vb=0):
    return LoopCandidate(pa, pb, va, vb, (vb - va) % 4, score, (score,) * 4, "cyclic")


BLOCKS = make_blocks(4 * 200)  # blocks of 8 panoramas, step 4 panoramas


def test_windows_are_five_whole_panoramas_centred_and_inside_the_owner_block():
    for pano in range(200):
        for v in range(4):
            b = owner_of_view(BLOCKS, 4 * pano + v)
            lo, hi = window_in_block(b, pano, 20)
            assert hi - lo == 20 and lo % 4 == 0
            assert b.start <= lo and hi <= b.stop
            assert lo <= 4 * pano < hi  # the candidate's panorama is in its window
    b = BLOCKS[10]  # panoramas 40..47, owns 40..43
    assert window_in_block(b, 42, 20) == (4 * 40, 4 * 45)  # centred would be 40..44
    assert window_in_block(b, 43, 20) == (4 * 41, 4 * 46)  # exactly centred
    assert window_in_block(b, 40, 20) == (4 * 40, 4 * 45)  # clamped at the start


def test_small_last_block_gives_the_whole_block():
    blocks = make_blocks(4 * 22)  # last block: panoramas 16..21 (6 panoramas)
    last = blocks[-1]
    assert window_in_block(last, 21, 20) == (4 * 17, 4 * 22)
    small = make_blocks(4 * 3)[0]
    assert window_in_block(small, 1, 20) == (0, 12)


def test_sides_and_same_block_drop():
    jobs = loop_jobs([cand(5, 150, 0.8, va=1, vb=3), cand(150, 151, 0.9)], BLOCKS, VerifyConfig())
    assert len(jobs) == 1
    j = jobs[0]
    assert j.block_a == owner_of_view(BLOCKS, 4 * 150 + 3) and j.block_b == owner_of_view(BLOCKS, 4 * 5 + 1)
    assert j.range_a[0] <= 4 * 150 < j.range_a[1] and j.range_b[0] <= 4 * 5 < j.range_b[1]
    assert j.view_ids[:20] == list(range(*j.range_a)) and len(j.view_ids) == 40


def test_best_score_kept_per_block_pair_not_the_largest_index():
    # both candidates fall in owner blocks (1, 37): panoramas 4..7 and 148..151
    weak_late = cand(5, 151, 0.70)
    strong_early = cand(4, 148, 0.90)
    other_pair = cand(20, 100, 0.75)
    jobs = loop_jobs([weak_late, other_pair, strong_early], BLOCKS, VerifyConfig())
    assert [j.candidate for j in jobs] == [strong_early, other_pair]
    two = loop_jobs([weak_late, other_pair, strong_early], BLOCKS, VerifyConfig(loops_per_block_pair=2))
    assert [j.candidate for j in two] == [strong_early, other_pair, weak_late]


def test_order_is_deterministic():
    cands = [cand(a, a + 100, 0.7 + 0.001 * (a % 7)) for a in range(0, 90, 3)]
    ref = loop_jobs(cands, BLOCKS, VerifyConfig())
    for seed in range(3):
        shuffled = cands[:]
        random.Random(seed).shuffle(shuffled)
        assert loop_jobs(shuffled, BLOCKS, VerifyConfig()) == ref
