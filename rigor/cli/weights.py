"""`rigor weights fetch da3|salad|grounded-sam [--dir DIR]`: download the checkpoints `rigor doctor` names,
verify them (size, full sha256 where the hub publishes it, the project's pinned prefix) and record them in the
user's weights file, so that the next `rigor run` and `rigor doctor` find them (docs/backends.md)."""
from __future__ import annotations

from pathlib import Path

DEFAULT_DIR = Path("~/.cache/rigor/weights")


def add_parser(sub) -> None:
    p = sub.add_parser("weights", help="download and verify the learned backends' checkpoints")
    actions = p.add_subparsers(dest="action", required=True, metavar="ACTION")
    f = actions.add_parser("fetch", help="download, verify and record one backend's checkpoints")
    f.add_argument("name", choices=["da3", "salad", "grounded-sam"], help="which checkpoints")
    f.add_argument("--dir", type=Path, default=DEFAULT_DIR, help=f"where to put them (default {DEFAULT_DIR})")
    f.add_argument("--salad-url", default=None, help="release URL of dino_salad.ckpt (default: the serizba/salad "
                                                     "v1.0.0 release); hub models follow HF_ENDPOINT")
    f.set_defaults(func=run)


def run(args) -> int:
    from rigor.backends.fetch import SALAD_URL, fetch
    from rigor.config.user_weights import record_weights

    updates = fetch(args.name, args.dir, salad_url=args.salad_url or SALAD_URL)
    path = record_weights(updates)
    for key, value in updates.items():
        print(f"rigor weights: {key} = {value}")
    print(f"recorded in {path}: `rigor run` uses them when the backend is chosen; `rigor doctor` checks them")
    return 0
