"""Conditional writes on S3 (a moto server): create if absent, replace and delete if unchanged; the probe
that finds a server ignoring them, and the fallback it leads to."""
from __future__ import annotations

import logging

import pytest
from s3_helpers import MotoS3

from rigor.errors import ConfigError
from rigor.io.store import ArtifactStore
from rigor.io.store_cas import S3Conditional


@pytest.fixture
def cas(s3_bucket) -> tuple[S3Conditional, str]:
    store = ArtifactStore(f"s3://{s3_bucket}/cas")
    got = store.fs.conditional()
    assert isinstance(got, S3Conditional)
    return got, f"{store.fs.root}/.locks/one.lock"


def test_create_replace_delete_are_compare_and_swap(cas, moto_s3, s3_bucket):
    c, path = cas
    first = c.create(path, b"a")
    assert first and c.create(path, b"b") is None  # the key exists: the second create loses
    assert c.read(path) == (b"a", first)
    assert c.replace(path, b"c", '"not-the-etag"') is None and c.read(path)[0] == b"a"
    second = c.replace(path, b"c", first)
    assert second and second != first and c.read(path) == (b"c", second)
    assert c.replace(path, b"d", first) is None  # the old version is gone
    assert not c.delete(path, first) and c.read(path)[0] == b"c"
    assert c.delete(path, second) and c.read(path) is None
    assert c.replace(path, b"e", second) is None and c.create(path, b"f")
    assert moto_s3.keys(s3_bucket, "cas/.locks/") == ["cas/.locks/one.lock"]  # the probe cleaned up


def test_server_ignoring_conditions_is_found_and_locks_fall_back(s3_bucket, caplog):
    lax = MotoS3(honour_conditions=False).start()  # in this process (s3_bucket: the AWS_* credentials)
    try:
        store = ArtifactStore(f"s3://{lax.bucket()}/lax", {"endpoint_url": lax.endpoint})
        with caplog.at_level(logging.WARNING, logger="rigor.io.store_cas"):
            assert store.fs.conditional() is None
        assert "does not honour conditional writes" in caplog.text and "fall back" in caplog.text
        with store.lock("abcd1234", timeout_s=5, ttl_s=30) as owner:  # the write-wait-read lease
            assert store.fs.read_json(f"{store.fs.root}/.locks/abcd1234.lock")["token"] == owner["token"]
    finally:
        lax.stop()


def test_store_options_and_environment_reach_the_client(s3_bucket, moto_s3, monkeypatch):
    monkeypatch.delenv("AWS_ENDPOINT_URL")
    monkeypatch.setenv("RIGOR_STORE_OPTIONS", f'{{"endpoint_url": "{moto_s3.endpoint}"}}')
    store = ArtifactStore(f"s3://{s3_bucket}/opts")
    assert store.fs.storage_options == {"endpoint_url": moto_s3.endpoint, "use_listings_cache": False,
                                        "max_concurrency": 1}
    store.write_json("x", "ab" * 8, {"v": 1})
    assert moto_s3.keys(s3_bucket, "opts/") == [f"opts/x/ab/{'ab' * 8}.json"]
    monkeypatch.setenv("RIGOR_STORE_OPTIONS", "[1]")
    with pytest.raises(ConfigError, match="JSON object"):
        ArtifactStore(f"s3://{s3_bucket}/opts")
