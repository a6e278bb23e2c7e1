"""The loop verification gate (paper §3.4; reference §7 item 4): every check must pass.

Inputs come from one joint prediction: attachment residuals ``err_a``/``err_b`` (mean point distance after
the attachment fits H_a, H_b, in block units, about metres), the induced loop scale ``s_ab = s_b / s_a``,
per-side rig acceptance (accepted 3/4-view rig groups / eligible complete panoramas) and the dense
cross-side check in the joint frame (by default with its structure check: the points off each side's
dominant planes must overlap too, ``verify.cross_side.structure_check``). Every failing check adds a
reason, in this fixed order: ``alignment_error_a, alignment_error_b, scale, rig_acceptance_a,
rig_acceptance_b, separation, cross_side_*`` (``cross_side_structure*`` last). ``separation`` is the
distance of the candidate's two panoramas in the joint prediction (block a's units): a loop joins a revisit,
not two places that merely see the same surfaces (``verify.max_separation_m``). Non-finite values fail their
check (fail closed).
"""
from __future__ import annotations

import math

from rigor.config.stages import VerifyConfig
from rigor.method.loops.cross_side import CrossSideResult, passes


def _le(x: float, bound: float) -> bool:
    return math.isfinite(x) and x <= bound


def _ge(x: float, bound: float) -> bool:
    return math.isfinite(x) and x >= bound


def gate_loop(err_a: float, err_b: float, scale: float, rig_acceptance_a: float, rig_acceptance_b: float,
              cross: CrossSideResult | None, cfg: VerifyConfig,
              separation_m: float = math.nan) -> tuple[bool, list[str]]:
    """Accept or reject one loop candidate. Returns ``(accepted, reasons)``; reasons are empty iff accepted.

    With ``cfg.enabled`` false every candidate is accepted (the DA3-Legacy baseline). With the cross-side
    check enabled, ``cross`` None or not "ok" gives ``cross_side_data``.
    """
    if not cfg.enabled:
        return True, []
    err_a, err_b, scale = float(err_a), float(err_b), float(scale)
    checks = [
        ("alignment_error_a", _le(err_a, cfg.max_alignment_error_m)),
        ("alignment_error_b", _le(err_b, cfg.max_alignment_error_m)),
        ("scale", math.isfinite(scale) and cfg.scale_min <= scale <= cfg.scale_max),
        ("rig_acceptance_a", _ge(float(rig_acceptance_a), cfg.min_rig_acceptance)),
        ("rig_acceptance_b", _ge(float(rig_acceptance_b), cfg.min_rig_acceptance)),
    ]
    if cfg.max_separation_m is not None:
        checks.append(("separation", _le(float(separation_m), cfg.max_separation_m)))
    reasons = [name for name, ok in checks if not ok]
    if cfg.cross_side.enabled:
        reasons += passes(cross if cross is not None else CrossSideResult.not_run(), cfg.cross_side)
    return not reasons, reasons
