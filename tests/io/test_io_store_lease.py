"""Lease locks on S3 through conditional writes (a moto server): of many processes and threads racing for one
lease exactly one wins; holders follow each other, never overlap; a dead holder's lease is taken over."""
from __future__ import annotations

import json
import logging
import subprocess
import sys
import threading
import time
from pathlib import Path

import pytest

from rigor.io.store import ArtifactStore
from rigor.io.store_lock import LockTimeoutError

REPO = Path(__file__).resolve().parents[2]
PROCESSES, THREADS = 3, 5
RACER = """
import sys, threading, time
sys.path.insert(0, sys.argv[1])
from rigor.io.store import ArtifactStore
from rigor.io.store_lock import LockTimeoutError
url, key, n = sys.argv[2], sys.argv[3], int(sys.argv[4])
stores = [ArtifactStore(url) for _ in range(n)]
assert all(s.fs.conditional() is not None for s in stores)
print("ready", flush=True)
sys.stdin.readline()
out = threading.Lock()
def say(*words):  # one whole line per racer: print() from threads can interleave "lost" and its newline
    with out:
        print(*words, flush=True)
def race(store):
    try:
        with store.lock(key, timeout_s=0, ttl_s=60) as owner:  # one attempt
            say("won", owner["token"])
            time.sleep(2)  # hold it while the others try and the test looks
    except LockTimeoutError:
        say("lost")
    except Exception as exc:  # one line per racer, whatever happens: the test shows it
        say("error", type(exc).__name__, repr(str(exc))[:300].replace(" ", "_"))
threads = [threading.Thread(target=race, args=(s,)) for s in stores]
[t.start() for t in threads]
[t.join() for t in threads]
"""


def _lock_key(bucket: str, prefix: str, key: str) -> str:
    return f"{prefix}/.locks/{key}.lock"


def test_exactly_one_of_many_racing_processes_and_threads_wins(s3_bucket, moto_s3):
    url, key = f"s3://{s3_bucket}/race", "feedc0de"
    procs = [subprocess.Popen([sys.executable, "-c", RACER, str(REPO), url, key, str(THREADS)], text=True,
                              stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
             for _ in range(PROCESSES)]
    try:
        assert [p.stdout.readline().strip() for p in procs] == ["ready"] * PROCESSES
        for p in procs:  # all at once: each process's threads try the moment it reads the line
            p.stdin.write("go\n")
            p.stdin.flush()
        lines = [p.stdout.readline().split() for p in procs for _ in range(THREADS)]
        winners = [ln[1] for ln in lines if ln[:1] == ["won"]]
        assert len(winners) == 1 and sum(ln == ["lost"] for ln in lines) == PROCESSES * THREADS - 1, \
            ([ln for ln in lines if ln != ["lost"]], [p.stderr.read() if p.poll() is not None else "(running)"
                                                      for p in procs])
        body = moto_s3.client().get_object(Bucket=s3_bucket, Key=_lock_key(s3_bucket, "race", key))["Body"]
        assert json.loads(body.read())["token"] == winners[0]  # the lease names the one winner
        assert [p.wait(60) for p in procs] == [0] * PROCESSES
    finally:
        for p in procs:
            p.kill()
            p.wait(10)
    assert moto_s3.keys(s3_bucket, "race/.locks/") == []  # released by the winner


def test_holders_follow_each_other_and_never_overlap(s3_bucket):
    store = ArtifactStore(f"s3://{s3_bucket}/serial")
    inside, peak, done, guard = [0], [0], [], threading.Lock()

    def hold(i: int) -> None:
        with store.lock("0badcafe", timeout_s=60, ttl_s=30):
            with guard:
                inside[0] += 1
                peak[0] = max(peak[0], inside[0])
            time.sleep(0.1)
            with guard:
                inside[0] -= 1
        done.append(i)

    threads = [threading.Thread(target=hold, args=(i,)) for i in range(6)]
    [t.start() for t in threads]
    [t.join(120) for t in threads]
    assert sorted(done) == list(range(6)) and peak[0] == 1


def test_a_live_lease_blocks_and_a_dead_holders_lease_is_taken_over(s3_bucket, moto_s3, caplog):
    store = ArtifactStore(f"s3://{s3_bucket}/dead")
    key, obj = "deadbeef", _lock_key(s3_bucket, "dead", "deadbeef")
    live = {"host": "elsewhere", "pid": 1, "token": "t-live", "expires_at": time.time() + 60}
    moto_s3.client().put_object(Bucket=s3_bucket, Key=obj, Body=json.dumps(live).encode())
    with pytest.raises(LockTimeoutError, match="still held"):
        with store.lock(key, timeout_s=0.3, ttl_s=30):
            pass
    dead = {**live, "token": "t-dead", "expires_at": time.time() - 1}  # its holder stopped renewing
    moto_s3.client().put_object(Bucket=s3_bucket, Key=obj, Body=json.dumps(dead).encode())
    with caplog.at_level(logging.WARNING, logger="rigor.io.store_lease"):
        with store.lock(key, timeout_s=5, ttl_s=30) as owner:
            body = moto_s3.client().get_object(Bucket=s3_bucket, Key=obj)["Body"].read()
            assert json.loads(body)["token"] == owner["token"]
    assert "took over the expired lease" in caplog.text
    assert moto_s3.keys(s3_bucket, "dead/.locks/") == []
