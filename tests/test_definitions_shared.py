"""One definitions library for every replica (engine.books), through the real app on both
KBs: what another replica saved is in scope for a PUT here at once, and for POST /rql here
from this replica's next sync round on."""

from __future__ import annotations

import time
from collections.abc import Iterator
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from fixtures_api import KEYS, seed

from api.app import create_app
from api.definitions import DefinitionLibrary
from api.runtime import open_engine
from engine.kb_protocol import open_kb
from engine.settings import Settings

BASE = "base n := fetch ({handle: n}) -['CanUse']-> (v)"
TWICE = "twice n := count (base n)"


@pytest.fixture(params=["sqlite", "postgresql"])
def kb_url(request: pytest.FixtureRequest) -> str:
    return "sqlite" if request.param == "sqlite" else request.getfixturevalue("postgres_url")


@pytest.fixture
def client(kb_url: str, tmp_path: Path) -> Iterator[TestClient]:
    """The app on one KB; its sync rounds 0.3 s apart, so a test can act in between."""
    settings = Settings(data_dir=tmp_path / "here", kb=kb_url, starter_knowledge="none",
                        sync_interval_s=0.3, api_keys=KEYS, anonymous_role="contribute")
    eng = open_engine(settings)
    seed(eng)
    try:
        with TestClient(create_app(settings, eng)) as c:
            yield c
    finally:
        eng.close()


def test_what_another_replica_saved_is_in_scope_here(client: TestClient, kb_url: str,
                                                     tmp_path: Path) -> None:
    data = tmp_path / ("here" if kb_url == "sqlite" else "there")  # another host's data dir
    kb = open_kb(kb_url, data)
    there = DefinitionLibrary(kb)
    try:
        there.save("base", BASE, user="ann")
        # a PUT is checked against the library as it stands in the KB, not as last synced
        r = client.put("/definitions/twice", json={"source": TWICE})
        assert r.status_code == 200, r.text
        deadline = time.monotonic() + 10
        while (r := client.post("/rql", json={"program": "twice 'human'"})).status_code != 200:
            assert r.json()["error"]["type"] == "rql_analysis", r.text
            assert time.monotonic() < deadline, "the saved definition never came into scope"
            time.sleep(0.05)
        assert r.json()["result"] == 2
        there.refresh()
        assert [d.name for d in there.list()] == ["base", "twice"]
    finally:
        there.close()
        kb.close()
