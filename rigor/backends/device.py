"""Device and autocast selection shared by the torch backends (DA3, SALAD, Grounded-SAM).

Policy (docs/architecture.md §4): CUDA autocast in bf16 when the GPU's compute capability is >= 8 (Ampere and
newer), fp16 below that; plain fp32 on CPU (CPU fp16 autocast is slow and DA3's own default would pick it).
"""
from __future__ import annotations

import contextlib
import logging

from rigor.errors import BackendError

log = logging.getLogger(__name__)

_DTYPE_NAMES = ("auto", "float32", "float16", "bfloat16")


def select_device(spec: str = "auto"):
    """``"auto" | "cpu" | "cuda" | "cuda:N"`` -> ``torch.device``; asking for CUDA without one is an error."""
    import torch

    spec = (spec or "auto").strip().lower()
    if spec == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    if spec == "cpu":
        return torch.device("cpu")
    if spec.startswith("cuda"):
        if not torch.cuda.is_available():
            raise BackendError(f"device '{spec}' was requested but CUDA is not available "
                               "(torch.cuda.is_available() is False); set device: auto or cpu")
        dev = torch.device(spec)
        if dev.index is not None and dev.index >= torch.cuda.device_count():
            raise BackendError(f"device '{spec}' does not exist: {torch.cuda.device_count()} CUDA device(s) visible")
        return dev
    raise BackendError(f"unknown device '{spec}': use auto, cpu, cuda or cuda:N")


def select_autocast_dtype(device, requested: str = "auto"):
    """Autocast dtype for ``device``; ``None`` means run in plain fp32 (no autocast).

    ``auto``: bf16 on CUDA with capability >= 8, fp16 on older CUDA, fp32 (None) on CPU.
    An explicit ``float16``/``bfloat16`` on CPU is honoured (slow, for experiments only).
    """
    import torch

    if requested not in _DTYPE_NAMES:
        raise BackendError(f"unknown dtype '{requested}': use one of {', '.join(_DTYPE_NAMES)}")
    if requested == "float32":
        return None
    if requested == "float16":
        return torch.float16
    if requested == "bfloat16":
        return torch.bfloat16
    if device.type != "cuda":
        return None
    major, _ = torch.cuda.get_device_capability(device)
    return torch.bfloat16 if major >= 8 else torch.float16


def autocast_context(device, dtype):
    """``torch.autocast`` for ``dtype`` on ``device``, or a null context when ``dtype`` is None (fp32)."""
    import torch

    if dtype is None:
        return contextlib.nullcontext()
    return torch.autocast(device_type=device.type, dtype=dtype)


def dtype_name(dtype) -> str:
    """``torch.bfloat16`` -> ``"bfloat16"``; ``None`` -> ``"float32"`` (for identities and logs)."""
    return "float32" if dtype is None else str(dtype).removeprefix("torch.")


def describe_device(device) -> str:
    """Human-readable device name: ``"cpu"`` or ``"cuda:0 (NVIDIA H100 80GB HBM3, sm_90)"``."""
    import torch

    if device.type != "cuda":
        return "cpu"
    index = device.index if device.index is not None else torch.cuda.current_device()
    major, minor = torch.cuda.get_device_capability(index)
    return f"cuda:{index} ({torch.cuda.get_device_name(index)}, sm_{major}{minor})"
