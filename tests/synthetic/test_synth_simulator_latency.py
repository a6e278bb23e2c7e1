"""predictor.simulated.latency_s_per_view: a timed stand-in for a GPU that sleeps, never changes a prediction
and never enters a cache key (tests/synthetic/test_synth_simulator.py holds the error model's tests)."""
from __future__ import annotations

import time

import numpy as np

from rigor.config import load_config
from rigor.pipeline.stage_keys import unit_key
from rigor.pipeline.units_front import PREDICT
from tests.synthetic.test_synth_simulator import predictor, views


def test_latency_sleeps_per_view_without_cpu_and_keeps_the_prediction():
    quick, slow = predictor(), predictor(latency_s_per_view=0.03)
    batch = views(range(3))  # 12 views -> at least 0.36 s
    ref = quick.predict(batch)
    wall0, cpu0 = time.perf_counter(), time.process_time()
    got = slow.predict(batch)
    wall, cpu = time.perf_counter() - wall0, time.process_time() - cpu0
    assert wall >= 12 * 0.03 - 1e-3
    assert cpu < 0.5 * wall  # slept, not spun
    for name in ("depth", "conf", "K", "T_block_cam", "images"):
        np.testing.assert_array_equal(getattr(got, name), getattr(ref, name))
    assert slow.identity == quick.identity


def test_latency_is_left_out_of_the_predict_key_and_the_seed_is_not():
    def key(**sim):
        cfg = load_config("fast", None, {f"predictor.simulated.{k}": v for k, v in sim.items()})
        return unit_key("predict", PREDICT, cfg, None, ["render-key"])

    base = key()
    assert key(latency_s_per_view=0.025) == base
    assert key(seed=1) != base
