"""Fixtures of the evaluation tests (helpers in eval_fixtures.py)."""
import numpy as np
import pytest
from eval_fixtures import make_room, make_walk

from rigor.io.tum import Trajectory


@pytest.fixture
def walk() -> Trajectory:
    return make_walk()


@pytest.fixture
def room() -> np.ndarray:
    return make_room()
