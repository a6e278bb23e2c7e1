"""A throwaway PostgreSQL server for tests, from Debian's `postgresql` package (installed by
scripts/setup-env.sh): `initdb` + `pg_ctl` in a private temporary directory, a free port on 127.0.0.1, the
unix socket in that directory, stopped and deleted on exit, also when the test fails.

The cluster is made the way the `postgres` image of deploy/compose.yaml makes its own: the superuser is
POSTGRES_USER with POSTGRES_PASSWORD, POSTGRES_DB is created, the socket trusts local users and TCP clients
authenticate with scram-sha-256. initdb and the server refuse to run as root, so when the tests run as root
(CI containers) the cluster is owned and run by an unprivileged user through `runuser -u USER --`: the
`postgres` user the Debian package creates, else `nobody`. A missing server fails the test with what to do
(no skip).
"""
from __future__ import annotations

import contextlib
import glob
import os
import pwd
import re
import shutil
import signal
import socket
import subprocess
import tempfile
import time
from pathlib import Path

INITDB_GLOB = "/usr/lib/postgresql/*/bin/initdb"
START_TIMEOUT_S, STOP_TIMEOUT_S = 60, 30


def bindir() -> Path:
    """The newest installed server's bin directory (Debian installs each major version side by side under
    /usr/lib/postgresql; other systems put initdb on PATH)."""
    found = sorted(glob.glob(INITDB_GLOB), key=lambda p: int(re.findall(r"/(\d+)/bin/", p)[0]))
    if found:
        return Path(found[-1]).parent
    on_path = shutil.which("initdb")
    if on_path and shutil.which("pg_ctl"):
        return Path(on_path).resolve().parent
    raise AssertionError(f"the PostgreSQL server is not installed (no {INITDB_GLOB}, no initdb on PATH): "
                         "run scripts/setup-env.sh (it installs postgresql with apt-get)")


def _owner() -> str | None:
    """Who runs the cluster: None = this user; as root, an unprivileged account that exists here."""
    if os.geteuid() != 0:
        return None
    if shutil.which("runuser") is None:
        raise AssertionError("running as root needs runuser (util-linux) to start PostgreSQL as another user")
    for name in ("postgres", "nobody"):
        with contextlib.suppress(KeyError):
            pwd.getpwnam(name)
            return name
    raise AssertionError("running as root and no unprivileged user (postgres, nobody) to own PostgreSQL")


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PostgresCluster:
    """One cluster under ``root``: ``start()``, then ``url(driver)`` for TCP clients, ``stop()`` always."""

    def __init__(self, root: Path, user: str, password: str, database: str) -> None:
        self.root, self.user, self.password, self.database = root, user, password, database
        self.bin, self.owner, self.port = bindir(), _owner(), _free_port()
        self.data, self.logfile = root / "data", root / "server.log"
        self.start_s = 0.0

    def url(self, driver: str = "postgresql") -> str:
        return f"{driver}://{self.user}:{self.password}@127.0.0.1:{self.port}/{self.database}"

    def _run(self, tool: str, *args: str, timeout: float = 120) -> str:
        cmd = [str(self.bin / tool), *args]
        if self.owner:
            cmd = ["runuser", "-u", self.owner, "--", *cmd]
        done = subprocess.run(cmd, cwd=self.root, capture_output=True, text=True, timeout=timeout)
        if done.returncode != 0:
            log = self.logfile.read_text()[-3000:] if self.logfile.exists() else ""
            raise RuntimeError(f"{tool} {' '.join(args)} failed ({done.returncode}):\n{done.stdout}\n"
                               f"{done.stderr}\n{log}")
        return done.stdout

    def start(self) -> float:
        """initdb, start, create the database; returns the seconds it took."""
        t0 = time.monotonic()
        if self.owner:
            os.chown(self.root, pwd.getpwnam(self.owner).pw_uid, -1)
        pwfile = self.root / "pwfile"
        pwfile.write_text(self.password + "\n")
        if self.owner:
            os.chown(pwfile, pwd.getpwnam(self.owner).pw_uid, -1)
        self._run("initdb", "-D", str(self.data), "-U", self.user, f"--pwfile={pwfile}", "-E", "UTF8",
                  "--auth-local=trust", "--auth-host=scram-sha-256", "--no-sync")
        # fsync off: the cluster is thrown away, and `pg_ctl stop` after a Prefect server's start took
        # 4.4 s here with it on (the shutdown checkpoint), 0.3 s with it off
        options = f"-p {self.port} -k {self.root} -c listen_addresses=127.0.0.1 -c fsync=off"
        self._run("pg_ctl", "-D", str(self.data), "-l", str(self.logfile), "-w", "-t", str(START_TIMEOUT_S),
                  "-o", options, "start", timeout=START_TIMEOUT_S + 30)
        self.psql("postgres", f'CREATE DATABASE "{self.database}" OWNER "{self.user}"')
        return time.monotonic() - t0

    def psql(self, database: str, sql: str) -> str:
        """One statement over the unix socket (trusted, like the image's local connections)."""
        return self._run("psql", "-h", str(self.root), "-p", str(self.port), "-U", self.user, "-d", database,
                         "-v", "ON_ERROR_STOP=1", "-At", "-c", sql)

    def stop(self) -> None:
        """pg_ctl's fast shutdown; if that fails, SIGQUIT then SIGKILL to the postmaster of the pid file."""
        if not (self.data / "postmaster.pid").exists():
            return
        with contextlib.suppress(RuntimeError, subprocess.TimeoutExpired):
            self._run("pg_ctl", "-D", str(self.data), "-m", "fast", "-w", "-t", str(STOP_TIMEOUT_S), "stop",
                      timeout=STOP_TIMEOUT_S + 10)
        pidfile = self.data / "postmaster.pid"
        if pidfile.exists():
            pid = int(pidfile.read_text().split()[0])
            for sig in (signal.SIGQUIT, signal.SIGKILL):
                try:
                    os.kill(pid, sig)
                except ProcessLookupError:
                    break
                time.sleep(2.0)


@contextlib.contextmanager
def postgres_cluster(user: str, password: str, database: str):
    """A started cluster with ``user``/``password``/``database``; stopped and deleted when the block exits.
    The directory is a short one under the system temp dir: a unix socket path has ~100 bytes, and pytest's
    tmp_path is private to its user, which the cluster's owner may not be."""
    root = Path(tempfile.mkdtemp(prefix="rigor-pg-"))
    try:
        cluster = PostgresCluster(root, user, password, database)
        try:
            cluster.start_s = cluster.start()
            yield cluster
        finally:
            cluster.stop()
    finally:
        shutil.rmtree(root, ignore_errors=True)
