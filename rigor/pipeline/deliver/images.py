"""Write the rendered views of a run as PNG files (and their static masks), the images a COLMAP model or a
nerfstudio dataset refers to."""
from __future__ import annotations

from pathlib import Path

import numpy as np

from rigor.geometry.views import N_VIEWS
from rigor.io.images import write_image
from rigor.pipeline.deliver.run_data import RunData, view_images


def write_view_images(run: RunData, image_dir: Path, mask_dir: Path | None = None) -> int:
    """``image_dir/<pano>_v<view>.png`` for every view; with ``mask_dir``, ``mask_dir/<same>.png`` uint8 with
    255 = static (usable) and 0 = masked (nerfstudio's convention), when the run has masks. Returns the
    number of masks written."""
    image_dir.mkdir(parents=True, exist_ok=True)
    n_masks = 0
    for p, views, masks in view_images(run):
        for v in range(N_VIEWS):
            name = RunData.view_name(N_VIEWS * p + v)
            write_image(image_dir / name, views[v])
            if mask_dir is not None and masks is not None:
                mask_dir.mkdir(parents=True, exist_ok=True)
                write_image(mask_dir / name, np.where(masks[v], 0, 255).astype(np.uint8))
                n_masks += 1
    return n_masks
