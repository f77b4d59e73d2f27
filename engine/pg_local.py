"""A throwaway local PostgreSQL cluster (``initdb`` + ``pg_ctl``) for tests, benchmarks and
development of the PostgreSQL KB (``engine.kb_postgres``), as ``engine.arcadedb`` is for
the Bolt store: no Docker, only Debian's ``postgresql`` package.

    with start_postgres(tmp_dir) as server:
        kb = open_kb(server.new_database(), data_dir)

PostgreSQL refuses to run as root: under root the cluster runs as the 'postgres' user (or
'nobody'), as Debian's own scripts do. Unless ``durable``, fsync is off: the cluster is a
scratch one, thrown away at ``stop``.
"""

from __future__ import annotations

import itertools
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from dataclasses import dataclass, field
from pathlib import Path
from types import TracebackType

USER = "robobrain"
SEARCH = ["/usr/lib/postgresql/17/bin", "/usr/lib/postgresql/16/bin",
          "/usr/lib/postgresql/15/bin"]


class PostgresError(RuntimeError):
    """The local cluster cannot start (missing binaries, or the server's own error)."""


def pg_bin(name: str) -> str:
    """The path of a PostgreSQL server program (PATH first, then Debian's version dirs)."""
    found = shutil.which(name) or next(
        (str(Path(d) / name) for d in SEARCH if (Path(d) / name).exists()), None)
    if found is None:
        raise PostgresError(f"PostgreSQL's '{name}' is not installed (looked in PATH and "
                            f"{SEARCH}): install the Debian package 'postgresql' (make test "
                            "does)")
    return found


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _as_server_user() -> list[str]:
    if os.geteuid() != 0:
        return []
    for user in ("postgres", "nobody"):
        try:
            pwd.getpwnam(user)
        except KeyError:
            continue
        return [shutil.which("runuser") or "/usr/sbin/runuser", "-u", user, "--"]
    raise PostgresError("running as root with no 'postgres' or 'nobody' user to run "
                        "PostgreSQL as")


@dataclass
class LocalPostgres:
    """A running cluster; ``url`` has no database (``new_database`` makes one)."""

    root: Path
    url: str
    _prefix: list[str] = field(default_factory=list)
    _names: itertools.count = field(default_factory=itertools.count)

    def new_database(self) -> str:
        """A fresh, empty database; its URL."""
        import psycopg

        name = f"kb_{os.getpid()}_{next(self._names)}"
        with psycopg.connect(f"{self.url}/postgres", autocommit=True) as db:
            db.execute(f'CREATE DATABASE "{name}"')
        return f"{self.url}/{name}"

    def stop(self) -> None:
        subprocess.run([*self._prefix, pg_bin("pg_ctl"), "-D", str(self.root / "data"), "-m",
                        "immediate", "-w", "stop"], capture_output=True, cwd=self.root)
        shutil.rmtree(self.root, ignore_errors=True)

    def __enter__(self) -> LocalPostgres:
        return self

    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> None:
        self.stop()


def start_postgres(parent: Path | None = None, *, max_connections: int = 200,
                   durable: bool = False) -> LocalPostgres:
    """initdb a cluster in a new temporary directory and start it on a free loopback port.
    ``durable``: fsync on and every commit flushed, as a production server (benchmarks);
    else a scratch cluster without either (tests)."""
    initdb, pg_ctl = pg_bin("initdb"), pg_bin("pg_ctl")
    root = Path(tempfile.mkdtemp(prefix="robobrain-pg-", dir=parent))
    root.chmod(0o755)
    data, sock = root / "data", root / "sock"
    data.mkdir()
    sock.mkdir()
    prefix = _as_server_user()
    if prefix:
        owner = pwd.getpwnam(prefix[2])
        for p in (data, sock):
            os.chown(p, owner.pw_uid, owner.pw_gid)
    port = _free_port()
    log = sock / "server.log"
    try:
        subprocess.run([*prefix, initdb, "-D", str(data), "-A", "trust", "-U", USER,
                        "-E", "UTF8", *([] if durable else ["--no-sync"])], check=True, capture_output=True, text=True,
                       cwd=root)
        sync = "" if durable else " -c fsync=off -c synchronous_commit=off"
        opts = (f"-p {port} -k {sock} -c listen_addresses=127.0.0.1 "
                f"-c max_connections={max_connections}{sync}")
        subprocess.run([*prefix, pg_ctl, "-D", str(data), "-o", opts, "-l", str(log), "-w",
                        "-t", "60", "start"], check=True, capture_output=True, text=True,
                       cwd=root)
    except subprocess.CalledProcessError as exc:
        tail = log.read_text()[-1500:] if log.exists() else ""
        shutil.rmtree(root, ignore_errors=True)
        raise PostgresError(f"the local PostgreSQL cluster did not start: "
                            f"{(exc.stderr or '')[-1500:]}{tail}") from None
    return LocalPostgres(root, f"postgresql://{USER}@127.0.0.1:{port}", prefix)
