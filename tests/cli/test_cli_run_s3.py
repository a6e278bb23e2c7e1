"""`rigor run --store s3://bucket/prefix` against an S3 server (moto, tests/s3_helpers.py): publish; a second
run reuses every unit except the one whose object was altered on the server, which is caught and computed
again; two worker processes computing a two-sequence batch on one store, no result lost, duplicates counted."""
from __future__ import annotations

import json
import os
import shlex
import subprocess
import sys
from collections import Counter
from pathlib import Path

import pytest

from rigor.cli import main
from rigor.io import runlog
from rigor.io.store import ArtifactStore

REPO = Path(__file__).resolve().parents[2]
SMALL = ["--no-flow", "--preset", "fast", "--set", "render.width_px=128", "--set", "render.height_px=96",
         "--set", "predictor.simulated.process_width_px=84", "--set", "predictor.simulated.process_height_px=56"]
PANORAMAS = 12  # two blocks of 32 views, one alignment edge
OUTPUTS = ("trajectory.tum", "views.tum", "camera_poses.txt", "reconstruction.ply")


@pytest.fixture(scope="module")
def captures(tmp_path_factory):
    """``captures(n)``: the first ``n`` of two small loop-world captures (seeds 1, 2), each made once."""
    from rigor.synthetic.capture_writer import synthesize_capture

    root, made = tmp_path_factory.mktemp("captures"), []

    def first(n: int) -> list[Path]:
        while len(made) < n:
            made.append(root / f"seed-{len(made) + 1}")
            synthesize_capture(made[-1], world="loop", n_panoramas=PANORAMAS, size=(256, 128), seed=len(made),
                               gt_vis_width=64)
        return made[:n]
    return first


def _statuses(out: Path) -> Counter:
    return Counter(u.status for u in runlog.load(out).units)


def _outputs(out: Path) -> dict[str, bytes]:
    return {name: (out / "reconstruction" / name).read_bytes() for name in OUTPUTS}


def test_run_publishes_then_reuses_all_but_an_altered_object(captures, s3_bucket, moto_s3, tmp_path,
                                                               monkeypatch):
    url, out, capture = f"s3://{s3_bucket}/rigor", tmp_path / "out", captures(1)[0]
    assert main(["run", str(capture), "--out", str(out), "--store", url, *SMALL]) == 0
    record = runlog.load(out)
    assert record.store == url and set(_statuses(out)) == {"executed"}
    keys = moto_s3.keys(s3_bucket, "rigor/")
    for u in record.units:  # published: a zarr group's completion marker, or the JSON object
        assert any(k.startswith(f"rigor/{u.kind}/{u.key[:2]}/{u.key}.") for k in keys), u.name
    assert not [k for k in keys if "/.locks/" in k]  # every lease released
    first = _outputs(out)

    victim = next(u for u in record.units if u.stage == "predict")
    group = f"rigor/{victim.kind}/{victim.key[:2]}/{victim.key}.zarr"
    chunk = sorted(k for k in keys if k.startswith(f"{group}/depth/c/"))[0]
    body = bytearray(moto_s3.client().get_object(Bucket=s3_bucket, Key=chunk)["Body"].read())
    body[len(body) // 2] ^= 0xFF  # one flipped byte, written straight to the server
    moto_s3.client().put_object(Bucket=s3_bucket, Key=chunk, Body=bytes(body))
    monkeypatch.delenv("AWS_ENDPOINT_URL")  # the second way in: the endpoint as a storage option
    opts = json.dumps({"endpoint_url": moto_s3.endpoint})
    assert main(["run", str(capture), "--out", str(out), "--store", url, "--store-options", opts, *SMALL]) == 0
    again = {u.name: u.status for u in runlog.load(out).units}  # only the altered unit is computed again
    assert again.pop(victim.name) == "executed" and set(again.values()) == {"reused"}
    assert ArtifactStore(url).is_valid(victim.kind, victim.key) and _outputs(out) == first


def test_a_missing_bucket_stops_the_run_with_one_line(captures, s3_bucket, tmp_path, capsys):
    out = tmp_path / "out"
    assert main(["run", str(captures(1)[0]), "--out", str(out), "--store", "s3://no-such-bucket-here/x", *SMALL]) == 2
    err = capsys.readouterr().err.strip()
    assert err.startswith("rigor: error: artifact store s3://no-such-bucket-here/x") and "create the bucket" in err
    assert "\n" not in err and not (out / "run.json").exists()


def _worker(captures: list[Path], root: Path, url: str, env: dict) -> subprocess.Popen:
    """One worker: the batch's sequences one after the other, each a `rigor run` on the shared store."""
    runs = [[sys.executable, "-m", "rigor", "run", str(c), "--out", str(root / c.name), "--store", url, *SMALL]
            for c in captures]
    script = " && ".join(shlex.join(cmd) for cmd in runs)
    return subprocess.Popen(["sh", "-c", script], env=env, cwd=REPO, stdout=subprocess.DEVNULL,
                            stderr=subprocess.PIPE, text=True)


@pytest.mark.slow
def test_two_workers_share_one_store_without_losing_or_repeating_units(captures, s3_bucket, tmp_path):
    url, batch = f"s3://{s3_bucket}/batch", captures(2)
    env = {**os.environ, "PYTHONPATH": str(REPO)}
    workers = [_worker(batch, tmp_path / f"worker-{i}", url, env) for i in range(2)]
    errors = [w.communicate(timeout=600)[1] for w in workers]
    assert [w.returncode for w in workers] == [0, 0], errors
    store, executed, units = ArtifactStore(url), Counter(), {}
    for i in range(2):
        for c in batch:
            for u in runlog.load(tmp_path / f"worker-{i}" / c.name).units:
                units[(u.kind, u.key)] = u.name
                executed[(u.kind, u.key)] += u.status == "executed"
                assert u.status in ("executed", "reused"), (i, c.name, u.name, u.status)
    duplicates = sum(n - 1 for n in executed.values() if n > 1)
    lost = [name for (kind, key), name in units.items() if not store.is_valid(kind, key)]
    print(f"\n{len(units)} units of 2 sequences, 2 workers: executed {sum(executed.values())}, "
          f"duplicates {duplicates}, lost {len(lost)}")
    assert lost == [] and duplicates == 0
    assert all(n == 1 for n in executed.values())  # each unit computed by exactly one of the workers
    for c in batch:
        assert _outputs(tmp_path / "worker-0" / c.name) == _outputs(tmp_path / "worker-1" / c.name)
