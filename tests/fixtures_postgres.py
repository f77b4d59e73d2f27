"""A throwaway PostgreSQL cluster for the PostgreSQL KB tests: ``initdb`` + ``pg_ctl`` on a
free port in a temporary directory, started once per test session and stopped at its end;
each test gets a database of its own (``postgres_url``).

Why a real server and not a fake: the KB's guarantees (one transaction per feed, the lease
row locked ``FOR UPDATE``) are PostgreSQL's, so only PostgreSQL can prove them. Missing
binaries fail the tests with how to install them; they are never skipped.
"""

from __future__ import annotations

import itertools
import os
import pwd
import shutil
import socket
import subprocess
import tempfile
from collections.abc import Iterator
from pathlib import Path

import psycopg
import pytest

USER = "robobrain"
_SEARCH = ["/usr/lib/postgresql/17/bin", "/usr/lib/postgresql/16/bin",
           "/usr/lib/postgresql/15/bin"]
_counter = itertools.count()


def pg_bin(name: str) -> str:
    """The path of a PostgreSQL server program (PATH first, then Debian's version dirs)."""
    found = shutil.which(name) or next(
        (str(Path(d) / name) for d in _SEARCH if (Path(d) / name).exists()), None)
    if found is None:
        pytest.fail(f"PostgreSQL's '{name}' is not installed (looked in PATH and {_SEARCH}): "
                    "install the Debian package 'postgresql' (make test does), then rerun",
                    pytrace=False)
    return found


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _as_server_user() -> list[str]:
    """PostgreSQL refuses to run as root: under root the cluster runs as 'postgres' (or
    'nobody'), as Debian's own scripts do."""
    if os.geteuid() != 0:
        return []
    for user in ("postgres", "nobody"):
        try:
            pwd.getpwnam(user)
        except KeyError:
            continue
        return [shutil.which("runuser") or "/usr/sbin/runuser", "-u", user, "--"]
    pytest.fail("running as root with no 'postgres' or 'nobody' user to run PostgreSQL as",
                pytrace=False)
    return []


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[str]:
    """The base URL (no database) of a PostgreSQL cluster of this test session."""
    initdb, pg_ctl = pg_bin("initdb"), pg_bin("pg_ctl")
    root = Path(tempfile.mkdtemp(prefix="robobrain-pg-"))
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
    run = {"check": True, "capture_output": True, "text": True, "cwd": root}
    try:
        subprocess.run([*prefix, initdb, "-D", str(data), "-A", "trust", "-U", USER,
                        "-E", "UTF8", "--no-sync"], **run)
        opts = (f"-p {port} -k {sock} -c listen_addresses=127.0.0.1 -c fsync=off "
                "-c max_connections=200 -c synchronous_commit=off")
        subprocess.run([*prefix, pg_ctl, "-D", str(data), "-o", opts, "-l",
                        str(sock / "server.log"), "-w", "-t", "60", "start"], **run)
    except subprocess.CalledProcessError as exc:
        log = sock / "server.log"
        tail = log.read_text()[-1500:] if log.exists() else ""
        shutil.rmtree(root, ignore_errors=True)
        pytest.fail(f"the throwaway PostgreSQL cluster did not start: {exc.stderr[-1500:]}"
                    f"{tail}", pytrace=False)
    try:
        yield f"postgresql://{USER}@127.0.0.1:{port}"
    finally:
        subprocess.run([*prefix, pg_ctl, "-D", str(data), "-m", "immediate", "-w", "stop"],
                       capture_output=True, cwd=root)
        shutil.rmtree(root, ignore_errors=True)


def new_database(server: str) -> str:
    """A fresh, empty database on ``server``; its URL."""
    name = f"kb_{os.getpid()}_{next(_counter)}"
    with psycopg.connect(f"{server}/postgres", autocommit=True) as db:
        db.execute(f'CREATE DATABASE "{name}"')
    return f"{server}/{name}"


@pytest.fixture
def postgres_url(postgres_server: str) -> str:
    """The URL of an empty database of its own for one test."""
    return new_database(postgres_server)
