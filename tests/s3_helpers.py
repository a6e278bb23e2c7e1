"""An S3-compatible server for the store tests: moto's S3 in server mode on a free local port, in a thread
(:class:`MotoS3`) or in its own process (:func:`spawn_moto_s3`, which runs this file), so that serving
requests does not compete with the test's own threads for one interpreter.

moto answers conditional writes (``If-None-Match: *``, ``If-Match``) by checking and then storing in two
steps, so two requests racing in its threads could both pass the check; S3 decides them atomically. The
server here holds one lock around each conditional PUT/DELETE, which is what S3 guarantees; with
``honour_conditions=False`` it drops those headers instead and stands for a server without conditional
writes. Every test makes its own bucket (:meth:`S3Endpoint.bucket`).
"""
from __future__ import annotations

import logging
import subprocess
import sys
import threading
import uuid

CONDITIONAL = ("HTTP_IF_NONE_MATCH", "HTTP_IF_MATCH")
CREDENTIALS = {"AWS_ACCESS_KEY_ID": "testing", "AWS_SECRET_ACCESS_KEY": "testing",
               "AWS_DEFAULT_REGION": "us-east-1"}


class S3Endpoint:
    """A running S3 server at ``endpoint``: what a client needs, a boto3 client, buckets and their keys."""

    def __init__(self, endpoint: str) -> None:
        self.endpoint = endpoint

    def env(self) -> dict[str, str]:
        """The variables botocore (hence s3fs) reads: endpoint and dummy credentials."""
        return {"AWS_ENDPOINT_URL": self.endpoint, **CREDENTIALS}

    def client(self):
        import boto3

        return boto3.client("s3", endpoint_url=self.endpoint, aws_access_key_id="testing",
                            aws_secret_access_key="testing", region_name="us-east-1")

    def bucket(self) -> str:
        """A new, empty bucket's name."""
        name = f"rigor-{uuid.uuid4().hex[:12]}"
        self.client().create_bucket(Bucket=name)
        return name

    def keys(self, bucket: str, prefix: str = "") -> list[str]:
        pages = self.client().get_paginator("list_objects_v2").paginate(Bucket=bucket, Prefix=prefix)
        return [o["Key"] for page in pages for o in page.get("Contents", [])]


class MotoS3(S3Endpoint):
    """``start()`` / ``stop()`` a moto S3 server in a thread of this process."""

    def __init__(self, honour_conditions: bool = True) -> None:
        from moto.moto_server.werkzeug_app import DomainDispatcherApplication, MotoRequestHandler, create_backend_app
        from werkzeug.serving import make_server

        logging.getLogger("werkzeug").setLevel(logging.ERROR)  # one line per request otherwise
        self.honour_conditions, self._lock = honour_conditions, threading.Lock()
        self._app = DomainDispatcherApplication(create_backend_app)
        self._server = make_server("127.0.0.1", 0, self._wsgi, threaded=True, request_handler=MotoRequestHandler)
        super().__init__(f"http://127.0.0.1:{self._server.server_port}")
        self._thread = threading.Thread(target=self._server.serve_forever, daemon=True)

    def _wsgi(self, environ, start_response):
        if environ["REQUEST_METHOD"] not in ("PUT", "DELETE") or not any(k in environ for k in CONDITIONAL):
            return self._app(environ, start_response)
        if not self.honour_conditions:
            for k in CONDITIONAL:
                environ.pop(k, None)
            return self._app(environ, start_response)
        with self._lock:  # check and store as one step, like S3
            return list(self._app(environ, start_response))

    def start(self) -> MotoS3:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._server.shutdown()
        self._thread.join(timeout=10)


class SpawnedMotoS3(S3Endpoint):
    """A :class:`MotoS3` in a child process; ``stop()`` ends it."""

    def __init__(self) -> None:
        self._proc = subprocess.Popen([sys.executable, __file__], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                                      text=True)
        line = self._proc.stdout.readline().strip()
        if not line.startswith("http://"):
            self.stop()
            raise RuntimeError(f"the moto server did not start (said {line!r})")
        super().__init__(line)

    def stop(self) -> None:
        self._proc.stdin.close()  # the child serves until its stdin closes
        try:
            self._proc.wait(timeout=20)
        except subprocess.TimeoutExpired:
            self._proc.kill()
            self._proc.wait(timeout=10)


if __name__ == "__main__":
    server = MotoS3().start()
    print(server.endpoint, flush=True)
    sys.stdin.read()
    server.stop()
