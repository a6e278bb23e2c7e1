"""A local stand-in for the Hugging Face hub and a release server: serves files with hub headers
(X-Repo-Commit, X-Linked-Etag = sha256, X-Linked-Size), honours Range requests, and can break a transfer off."""
from __future__ import annotations

import hashlib
import threading
from dataclasses import dataclass, field
from http.server import BaseHTTPRequestHandler, ThreadingHTTPServer


@dataclass
class Served:
    data: bytes
    sha256: str | None = None          # what the metadata claims (default: the true digest)
    cut_at: int | None = None          # stop sending after this absolute byte offset (a broken transfer)
    ranges: list = field(default_factory=list)

    def claimed(self) -> str:
        return self.sha256 or hashlib.sha256(self.data).hexdigest()


class _Handler(BaseHTTPRequestHandler):
    files: dict[str, Served] = {}

    def log_message(self, *args):  # quiet
        pass

    def _headers(self, f: Served, start: int) -> None:
        self.send_response(206 if start else 200)
        self.send_header("X-Repo-Commit", "0" * 40)
        self.send_header("ETag", f'"{f.claimed()}"')
        self.send_header("X-Linked-Etag", f'"{f.claimed()}"')
        self.send_header("X-Linked-Size", str(len(f.data)))
        self.send_header("Content-Length", str(len(f.data) - start))
        self.send_header("Accept-Ranges", "bytes")
        if start:
            self.send_header("Content-Range", f"bytes {start}-{len(f.data) - 1}/{len(f.data)}")
        self.end_headers()

    def _file(self) -> Served | None:
        f = self.files.get(self.path.split("?")[0])
        if f is None:
            self.send_response(404)
            self.send_header("Content-Length", "0")
            self.end_headers()
        return f

    def do_HEAD(self):
        f = self._file()
        if f is not None:
            self._headers(f, 0)

    def do_GET(self):
        f = self._file()
        if f is None:
            return
        rng = self.headers.get("Range")
        start = int(rng.split("=")[1].split("-")[0]) if rng else 0
        f.ranges.append(start)
        self._headers(f, start)
        stop = len(f.data) if f.cut_at is None else max(start, f.cut_at)
        self.wfile.write(f.data[start:stop])
        if f.cut_at is not None:
            self.close_connection = True


class WeightsServer:
    """``with WeightsServer() as s: s.files["/repo/resolve/main/x"] = Served(b"...")``; ``s.url``."""

    def __enter__(self) -> "WeightsServer":
        handler = type("Handler", (_Handler,), {"files": {}})
        self.files = handler.files
        self.httpd = ThreadingHTTPServer(("127.0.0.1", 0), handler)
        self.url = f"http://127.0.0.1:{self.httpd.server_address[1]}"
        threading.Thread(target=self.httpd.serve_forever, daemon=True).start()
        return self

    def __exit__(self, *exc) -> None:
        self.httpd.shutdown()
        self.httpd.server_close()
