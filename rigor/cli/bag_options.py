"""Options of the bag front end shared by `rigor run BAG` and `rigor stitch BAG` (docs/bags.md)."""
from __future__ import annotations

from pathlib import Path

from rigor.errors import CaptureError, ConfigError


def add_bag_args(p) -> None:
    p.add_argument("--calib", type=Path, help="Kalibr camchain of the rig (kalibr_imucam_chain.yaml); needed "
                   "for a ROS 2 bag")
    p.add_argument("--device-mask", action="append", default=[], metavar="CAM=PNG",
                   help="fisheye device mask of cam0 or cam1 (255 = not image), e.g. cam0=mask_cam0.png")
    p.add_argument("--rate-hz", type=float, default=None, help="panorama rate taken from a bag (default 3)")


def bag_overrides(args) -> list[str]:
    """``--set`` items of the bag options (appended to the user's own)."""
    return [f"bag.rate_hz={args.rate_hz}"] if args.rate_hz is not None else []


def mask_paths(args) -> dict[str, Path]:
    out = {}
    for item in args.device_mask:
        cam, sep, path = item.partition("=")
        if not sep or cam not in ("cam0", "cam1"):
            raise ConfigError(f"--device-mask expects cam0=PNG or cam1=PNG, got {item!r}")
        if not Path(path).is_file():
            raise ConfigError(f"--device-mask {item}: file not found")
        out[cam] = Path(path)
    return out


def synthetic_bag(bag_dir: Path) -> bool:
    """A bag written by `rigor synth --format rosbag` (its ground truth lies beside the bag folder)."""
    return (Path(bag_dir).parent / "gt/world.json").is_file()


def require_calib(args, bag_dir: Path) -> None:
    """A bag cannot be stitched without its calibration: say so before anything is written."""
    if args.calib is None:
        raise CaptureError(f"{bag_dir}: a ROS 2 bag needs --calib kalibr_imucam_chain.yaml (the rig's Kalibr "
                           "camchain) to be stitched")


def stitch_from_args(args, bag_dir: Path, cfg, store_url: str, out_capture: Path, progress=None):
    """Read the calibration and masks of ``args``, stitch the bag into ``out_capture``; returns the Capture."""
    from rigor.io.calib import read_kalibr
    from rigor.io.store import ArtifactStore
    from rigor.pipeline.units_stitch import load_masks, stitch_bag

    require_calib(args, bag_dir)
    calib = read_kalibr(args.calib)
    masks = load_masks(calib, mask_paths(args))
    return stitch_bag(bag_dir, calib, args.calib, masks, cfg, ArtifactStore(store_url), out_capture, progress)
