"""A retrieved loop candidate: the record that retrieval (cyclic and single-view) hands to the loop jobs."""
from __future__ import annotations

from dataclasses import dataclass

from rigor.core.descriptor_scores import VIEWS
from rigor.core.records import JsonRecord


@dataclass(frozen=True)
class LoopCandidate(JsonRecord):
    """A retrieved panorama pair. ``pano_a`` < ``pano_b`` (earlier, later); ``view_a``/``view_b`` are the
    representative views (global ids ``4 pano + view``); ``shift`` the cyclic shift q* (single-view mode:
    ``(view_b - view_a) mod 4``); ``score`` the diagonal mean (single-view: the image similarity);
    ``view_scores`` the four values of the selected diagonal; ``mode`` "cyclic" or "single_view"."""

    pano_a: int
    pano_b: int
    view_a: int
    view_b: int
    shift: int
    score: float
    view_scores: tuple[float, float, float, float]
    mode: str

    @property
    def global_view_a(self) -> int:
        return VIEWS * self.pano_a + self.view_a

    @property
    def global_view_b(self) -> int:
        return VIEWS * self.pano_b + self.view_b
