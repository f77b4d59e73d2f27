"""API fixtures: a seeded store, the app in-process, and a real server process on loopback."""

from __future__ import annotations

import os
import socket
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import httpx
import pytest
from fastapi.testclient import TestClient

from api.app import create_app
from api.runtime import open_engine
from engine.runtime import Engine
from engine.settings import Settings
from ingest.parser import submit_feeds

KEYS = {"read-key": "read", "contrib-key": "contribute", "admin-key": "admin"}
ADMIN = {"X-API-Key": "admin-key"}

# A small kitchen: the paper's examples (Human CanUse, egg HasAttribute, sweet tea) and a
# high-degree hub for paging.
SEED_FEEDS: list[dict[str, Any]] = [
    {
        "source": "kitchen-lab", "source_version": "1",
        "nodes": [
            {"handle": "human", "name": "Human", "type": "Concept"},
            {"handle": "cup", "name": "cup", "type": "Object"},
            {"handle": "mug.n.04", "name": "mug", "type": "Concept"},
            {"handle": "mug.n.01", "name": "mug", "type": "Concept"},
            {"handle": "drinking_vessel.n.01", "name": "drinking vessel", "type": "Concept"},
            {"handle": "egg", "name": "egg", "type": "Object"},
            {"handle": "fragile", "name": "fragile", "type": "Attribute"},
            {"handle": "sweet_tea", "name": "sweet tea", "type": "Object"},
            {"handle": "refrigerator", "name": "refrigerator", "type": "Object"},
            {"handle": "drinking", "name": "drinking", "type": "Affordance"},
        ],
        "edges": [
            {"src": "human", "type": "CanUse", "dst": "cup"},
            {"src": "human", "type": "CanUse", "dst": "mug.n.04"},
            {"src": "mug.n.04", "type": "IsTypeOf", "dst": "drinking_vessel.n.01"},
            {"src": "cup", "type": "IsTypeOf", "dst": "drinking_vessel.n.01"},
            {"src": "cup", "type": "HasAffordance", "dst": "drinking"},
            {"src": "egg", "type": "HasAttribute", "dst": "fragile"},
            {"src": "sweet_tea", "type": "HasLocation", "dst": "refrigerator"},
        ],
    },
    {
        "source": "hub-lab",
        "nodes": [{"handle": "hub", "name": "hub", "type": "Concept"}]
        + [{"handle": f"spoke{i:03d}", "name": f"spoke {i}"} for i in range(120)],
        "edges": [{"src": f"spoke{i:03d}", "type": "IsTypeOf", "dst": "hub"}
                  for i in range(120)]
        + [{"src": "hub", "type": "HasPart", "dst": f"spoke{i:03d}"} for i in range(5)],
    },
]


def seed(engine: Engine) -> None:
    submit_feeds(engine.kb, SEED_FEEDS)
    engine.drain()


@pytest.fixture
def api_settings(tmp_path: Path) -> Settings:
    """Anonymous requests contribute (as on a laptop); admin needs ADMIN."""
    return Settings(data_dir=tmp_path / "data", starter_knowledge="none", sync_interval_s=0.05,
                    api_keys=KEYS, anonymous_role="contribute")


@pytest.fixture
def seeded_engine(api_settings: Settings) -> Iterator[Engine]:
    eng = open_engine(api_settings)  # with the schema checks, as create_app opens it
    seed(eng)
    yield eng
    eng.close()


@pytest.fixture
def client(api_settings: Settings, seeded_engine: Engine) -> Iterator[TestClient]:
    """The app in-process on the seeded store."""
    with TestClient(create_app(api_settings, seeded_engine), raise_server_exceptions=False) as c:
        yield c


@pytest.fixture
def keyed_client(tmp_path: Path) -> Iterator[TestClient]:
    """The app with API keys and anonymous read only."""
    settings = Settings(data_dir=tmp_path / "keyed", starter_knowledge="none", api_keys=KEYS,
                        anonymous_role="read", sync_interval_s=0.05)
    eng = open_engine(settings)
    seed(eng)
    try:
        with TestClient(create_app(settings, eng), raise_server_exceptions=False) as c:
            yield c
    finally:
        eng.close()


def free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def wait_ready(url: str, proc: subprocess.Popen, timeout: float = 60.0) -> None:
    deadline = time.monotonic() + timeout
    while time.monotonic() < deadline:
        if proc.poll() is not None:
            raise RuntimeError(f"server exited with {proc.returncode}")
        try:
            if httpx.get(url + "/readyz", timeout=1.0).status_code == 200:
                return
        except httpx.HTTPError:
            pass
        time.sleep(0.1)
    raise TimeoutError(f"{url} not ready after {timeout}s")


def start_server(data_dir: Path, *, workers: int = 1, env: dict[str, str] | None = None
                 ) -> tuple[subprocess.Popen, str]:
    """``robobrain serve`` as a real process on a free loopback port."""
    port = free_port()
    full_env = {**os.environ, "ROBOBRAIN_DATA_DIR": str(data_dir),
                "ROBOBRAIN_STARTER_KNOWLEDGE": "none", "ROBOBRAIN_SYNC_INTERVAL_S": "0.05",
                **(env or {})}
    cmd = [sys.executable, "-c", "from api.cli import app; app(prog_name='robobrain')",
           "serve", "--port", str(port),
           "--workers", str(workers), "--log-level", "warning"]
    proc = subprocess.Popen(cmd, env=full_env, cwd=Path(__file__).parent.parent,
                            stdout=subprocess.PIPE, stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        wait_ready(url, proc)
    except BaseException:
        proc.kill()
        out = proc.communicate()[0].decode(errors="replace")
        raise RuntimeError(f"robobrain serve did not start:\n{out[-3000:]}") from None
    return proc, url


def stop_server(proc: subprocess.Popen) -> str:
    proc.terminate()
    try:
        out = proc.communicate(timeout=20)[0]
    except subprocess.TimeoutExpired:
        proc.kill()
        out = proc.communicate()[0]
    return out.decode(errors="replace")


@pytest.fixture
def live_server(tmp_path: Path) -> Iterator[str]:
    """A seeded data dir served by a real ``robobrain serve`` process."""
    settings = Settings(data_dir=tmp_path / "live", starter_knowledge="none")
    eng = Engine(settings)
    seed(eng)
    eng.close()
    proc, url = start_server(settings.data_dir)
    try:
        yield url
    finally:
        stop_server(proc)


def assert_envelope(resp: Any, status: int, type_: str | None = None) -> dict[str, Any]:
    """The locked error shape: exactly {"error": {"type", "message", "details"}}."""
    assert resp.status_code == status, resp.text
    body = resp.json()
    assert set(body) == {"error"}, body
    assert set(body["error"]) == {"type", "message", "details"}, body
    assert isinstance(body["error"]["type"], str) and body["error"]["type"]
    assert isinstance(body["error"]["message"], str) and body["error"]["message"]
    if type_ is not None:
        assert body["error"]["type"] == type_, body
    return body["error"]


def wait_status(client: TestClient, doc_id: str, want: str = "applied") -> dict[str, Any]:
    for _ in range(200):
        doc = client.get(f"/feeds/{doc_id}").json()
        if doc["status"] != "queued":
            break
        time.sleep(0.02)
    assert doc["status"] == want, doc
    return doc
