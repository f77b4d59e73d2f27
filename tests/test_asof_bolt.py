"""As-of answers and exports on a Bolt deployment (ArcadeDB's Bolt server, as Neo4j's
stand-in): the past comes from a memory graph rebuilt from the KB (docs/asof.md)."""

from __future__ import annotations

from pathlib import Path

from fastapi.testclient import TestClient
from fixtures_api import seed
from test_asof_api import CAN_USE, PAPER, _add_feed, _handles

from api.app import create_app
from api.offline import OfflineClient
from engine import export as ex
from engine.runtime import Engine
from engine.settings import Settings


def test_on_bolt_as_of_and_export_answer_as_the_database_did(bolt_store, tmp_path: Path
                                                             ) -> None:
    """A Bolt deployment: live answers come from the database (Cypher), as-of answers from
    a memory graph rebuilt from the KB (docs/asof.md), and they agree; the export of the
    database's graph answers offline as it did."""
    settings = Settings(data_dir=tmp_path / "bolt", starter_knowledge="none",
                        sync_interval_s=0.05, anonymous_role="contribute")
    eng = Engine(settings, store=bolt_store)
    seed(eng)
    try:
        with TestClient(create_app(settings, eng), raise_server_exceptions=False) as c:
            then = [c.post("/rql", json={"program": p}).json() for p in PAPER]
            rbk = c.get("/export", params={"program": PAPER}).content
            _add_feed(c)
            for p, want in zip(PAPER, then, strict=True):
                past = c.post("/rql", json={"program": p, "as_of": 2}).json()
                assert past["result"] == want["result"], p
            assert "plate" in _handles(c.post("/rql", json={"program": CAN_USE}).json())
        rb = OfflineClient(ex.save(rbk, tmp_path / "robot.rbk"))
        for p, want in zip(PAPER, then, strict=True):
            assert rb.query(p).value == want["result"], p
    finally:
        eng.close()
