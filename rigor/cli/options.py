"""Options shared by `rigor run`, `rigor demo` and `rigor ablate`, and the effective config they build.

The config package is imported where it is used: `rigor status` takes only the store option from here."""
from __future__ import annotations

from typing import TYPE_CHECKING

from rigor.errors import ConfigError

if TYPE_CHECKING:
    from rigor.config import RigorConfig


def add_config_args(p, preset_default: str = "paper", preset_help: str = "named preset") -> None:
    from rigor.config import PRESETS

    p.add_argument("--config", help="YAML file with config overrides")
    p.add_argument("--preset", default=preset_default, choices=list(PRESETS), help=preset_help)
    p.add_argument("--predictor", choices=["simulated", "da3"], help="predictor (default: simulated on synthetic "
                   "captures, da3 otherwise)")
    p.add_argument("--weights", help="DA3 checkpoint directory (config.json + model.safetensors)")
    p.add_argument("--descriptor", choices=["classical", "salad"], help="loop descriptor")
    p.add_argument("--descriptor-weights", help="SALAD checkpoint (dino_salad.ckpt)")
    p.add_argument("--masker", choices=["oracle", "none", "hog", "grounded-sam"], help="person masker")
    p.add_argument("--static-mask", help="equirect device mask PNG (nonzero = suppress)")
    p.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                   help="override any config field, e.g. --set verify.scale_max=1.3 (YAML value)")
    p.add_argument("--camera-height-m", type=float, help="camera height above the floor (m): scale a non-metric "
                   "predictor's walk from the floor plane below it (config scale.camera_height_m)")
    p.add_argument("--store", help="artifact store URL (default OUT/artifacts), e.g. s3://bucket/prefix; share "
                   "it between runs/workers")
    add_store_options_arg(p)
    p.add_argument("--force", action="store_true", help="allow an output directory of another capture")
    p.add_argument("--no-flow", action="store_true", help="run the stages directly, without Prefect")


def add_store_options_arg(p) -> None:
    p.add_argument("--store-options", metavar="JSON", help="storage options of a store URL as a JSON object, "
                   "e.g. '{\"endpoint_url\": \"http://minio:9000\"}' (sets RIGOR_STORE_OPTIONS; credentials "
                   "rather in AWS_* variables: see docs/deployment.md)")


def config_from_args(args, synthetic: bool) -> RigorConfig:
    import yaml

    from rigor.config import load_config
    from rigor.config.user_weights import read_weights_file, weights_overrides

    over: dict = {}
    for item in args.set:
        if "=" not in item:
            raise ConfigError(f"--set expects KEY=VALUE, got {item!r}")
        k, v = item.split("=", 1)
        over[k.strip()] = yaml.safe_load(v)
    over["predictor.kind"] = args.predictor or ("simulated" if synthetic else "da3")
    if args.weights:
        over["predictor.da3.weights"] = args.weights
    if args.descriptor:
        over["descriptor.kind"] = args.descriptor
    if args.descriptor_weights:
        over["descriptor.salad.weights"] = args.descriptor_weights
    over["masker.kind"] = args.masker or ("oracle" if synthetic else "none")
    if args.static_mask:
        over["masker.static_mask"] = args.static_mask
    if getattr(args, "camera_height_m", None) is not None:
        over["scale.camera_height_m"] = args.camera_height_m
    cfg = load_config(args.preset, args.config, over)
    recorded = weights_overrides(cfg, read_weights_file())  # what `rigor weights fetch` recorded
    return load_config(args.preset, args.config, {**recorded, **over}) if recorded else cfg

