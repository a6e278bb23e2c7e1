"""Config of the run's schedule (rigor/pipeline/schedule.py). No stage declares it, so it never enters a
cache key: the schedule changes when units run, never what they compute."""
from __future__ import annotations

from typing import Literal

from pydantic import Field

from rigor.config.base import Section


class ScheduleConfig(Section):
    mode: Literal["pipelined", "barrier"] = Field(
        "pipelined", description="pipelined: each unit starts as soon as its inputs exist (render chunk k+1 "
        "while block k is predicted, back end of block k while block k+1 is predicted); barrier: stage by "
        "stage, every render, then every prediction, ... (same outputs)")
    cpu_workers: int = Field(
        2, ge=1, description="units other than predictions that run at once (predictions: one at a time, "
        "on the device lane); the flow's task runner has RIGOR_WORKERS + 1 threads")
    batch_units: int = Field(
        4, ge=1, description="ready per-chunk / per-block units (render, describe, predict, align, repair, "
        "joint, verify) a lane starts together, one after the other, as one launch: one Prefect task run in "
        "the flow, so Prefect's cost per task run is paid once per batch; never more than the lane's share of "
        "the ready units, so no slot waits; 1: every unit its own task run")
