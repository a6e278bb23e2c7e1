"""Test helper: write a DA3 network as a checkpoint dir in DA3's published layout (shared by the DA3 tests)."""
from __future__ import annotations

import json
from pathlib import Path


def save_checkpoint(net, directory: Path, model_name: str = "da3-small") -> Path:
    """Our own checkpoint writer in DA3's published layout (config.json + model.safetensors with the
    ``DepthAnything3`` wrapper prefix "model.", shared tensors deduped). Returns ``directory``."""
    import torch
    from safetensors.torch import save_model

    class Wrapper(torch.nn.Module):
        def __init__(self):
            super().__init__()
            self.model = net

    directory.mkdir(parents=True, exist_ok=True)
    (directory / "config.json").write_text(json.dumps({"model_name": model_name}))
    save_model(Wrapper(), str(directory / "model.safetensors"))
    return directory
