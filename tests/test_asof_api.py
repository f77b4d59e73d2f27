"""As-of answers and offline exports through the API (POST /rql as_of, GET /export), the
Python client against a real server, and the CLI (query --as-of / --graph file:, export)."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from fixtures_api import assert_envelope, wait_status
from typer.testing import CliRunner

from api.cli import app
from api.client import RoboBrainClient
from api.offline import OfflineClient
from engine import export as ex

CAN_USE = "fetch ({name: 'Human'}) -> ['CanUse'] -> (v)"
PAPER = [
    "fetch(({name: 'Human'}) -> ['CanUse'] -> (v))",
    "objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)\n"
    "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)\n"
    "map(\\u -> affordances u.name) objects",
    "attributes n := fetch({name: n}) -> ['HasAttribute'] -> (v)\nattributes 'egg'",
]
NEW_FEED = {"source": "lab-2", "nodes": [{"handle": "human", "name": "Human"},
                                         {"handle": "plate", "name": "plate",
                                          "type": "Object"}],
            "edges": [{"src": "human", "type": "CanUse", "dst": "plate"}]}


def _handles(answer: dict[str, Any]) -> list[str]:
    return [v["handle"] for v in answer["result"]]


def _add_feed(client: Any) -> None:
    resp = client.post("/feeds", json=NEW_FEED)
    assert resp.status_code in (200, 201, 202), resp.text
    wait_status(client, resp.json()["ids"][0])


def test_post_rql_as_of_answers_as_the_graph_stood_and_says_which_position(client) -> None:
    live = client.post("/rql", json={"program": CAN_USE}).json()
    assert "as_of" not in live
    _add_feed(client)
    now = client.post("/rql", json={"program": CAN_USE}).json()
    assert "plate" in _handles(now)
    before = client.post("/rql", json={"program": CAN_USE, "as_of": 2}).json()
    assert _handles(before) == _handles(live)
    assert before["as_of"]["position"] == 2 and before["as_of"]["requested"] == 2
    t = before["as_of"]["time"]
    by_time = client.post("/rql", json={"program": CAN_USE, "as_of": t}).json()
    assert by_time["as_of"]["position"] == 2 and _handles(by_time) == _handles(live)
    assert client.post("/rql", json={"program": CAN_USE, "as_of": 0}).json()["result"] == []


@pytest.mark.parametrize("as_of,message", [
    (99, "past the KB's last position 3"), ("last week", "ISO 8601 time"), (-1, "negative"),
])
def test_a_bad_as_of_is_a_422_saying_what_to_write(client, as_of: Any, message: str) -> None:
    _add_feed(client)
    resp = client.post("/rql", json={"program": CAN_USE, "as_of": as_of})
    body = assert_envelope(resp, 422)
    assert message in body["message"] and body["details"]["field"] == "as_of"


def test_get_export_answers_the_paper_programs_offline_as_the_server_did(client,
                                                                         tmp_path: Path) -> None:
    client.put("/definitions/usable", json={"source": "usable := " + CAN_USE})
    programs = [*PAPER, "usable"]
    online = [client.post("/rql", json={"program": p}).json() for p in programs]
    resp = client.get("/export", params={"program": programs})
    assert resp.status_code == 200, resp.text
    assert resp.headers["x-robobrain-position"] == "2"
    rb = OfflineClient(ex.save(resp.content, tmp_path / "robot.rbk"))
    assert rb.position == 2 and rb.subgraph.library[0]["name"] == "usable"
    for program, want in zip(programs, online, strict=True):
        got = rb.query(program)
        assert (got.value, got.truncated) == (want["result"], want["truncated"]), program


def test_get_export_since_is_only_the_update_and_applying_it_equals_a_fresh_export(client
                                                                                   ) -> None:
    old = client.get("/export", params={"program": PAPER}).content
    _add_feed(client)
    fresh = client.get("/export", params={"program": PAPER}).content
    resp = client.get("/export", params={"program": PAPER, "since": 2})
    assert resp.headers["x-robobrain-export"] == "update"
    delta = ex.read_delta(resp.content)
    assert delta.changes and {d["handle"] for d in delta.put_nodes} <= {"human", "plate"}
    assert ex.write(ex.apply_delta(ex.read(old), delta)) == fresh


def test_get_export_refuses_bad_requests_with_the_envelope(client) -> None:
    body = assert_envelope(client.get("/export", params={"program": "fetch (a) -> ['CanUs'] "
                                                                    "-> (b)"}), 422)
    assert body["type"].startswith("rql_")
    body = assert_envelope(client.get("/export", params={"program": CAN_USE,
                                                         "params": "[1]"}), 422)
    assert "JSON object" in body["message"]
    body = assert_envelope(client.get("/export", params={"program": CAN_USE, "since": 9}), 422)
    assert "past this export's position 2" in body["message"]


def test_the_client_exports_updates_and_answers_offline(live_server: str,
                                                        tmp_path: Path) -> None:
    path = tmp_path / "robot.rbk"
    with RoboBrainClient(live_server) as rb:
        ids = rb.submit_feed({"source": "lab", "nodes": [
            {"handle": "human", "name": "Human"}, {"handle": "cup", "name": "cup"}],
            "edges": [{"src": "human", "type": "CanUse", "dst": "cup"}]})
        rb.wait_feed(ids[0])
        first = rb.query(CAN_USE)
        rb.export_file(path, CAN_USE)
        position = OfflineClient(path).position
        rb.wait_feed(rb.submit_feed(NEW_FEED)[0])
        assert rb.query(CAN_USE, as_of=position).value == first.value
        assert rb.query(CAN_USE, as_of=position).raw["as_of"]["position"] == position
        assert rb.update_file(path) > 0
        now = rb.query(CAN_USE)
        assert OfflineClient(path).query(CAN_USE).value == now.value
        assert path.read_bytes() == rb.export(CAN_USE)


def _cli(data_dir: Path, *args: str) -> Any:
    return CliRunner().invoke(app, ["--data-dir", str(data_dir), *args],
                              env={"ROBOBRAIN_STARTER_KNOWLEDGE": "none"})


def test_cli_query_as_of_export_update_and_offline(tmp_path: Path) -> None:
    data = tmp_path / "data"
    (tmp_path / "f1.json").write_text(json.dumps({"source": "lab", "nodes": [
        {"handle": "human", "name": "Human"}, {"handle": "cup", "name": "cup"}],
        "edges": [{"src": "human", "type": "CanUse", "dst": "cup"}]}))
    (tmp_path / "f2.json").write_text(json.dumps(NEW_FEED))
    plan = tmp_path / "plan.rql"
    plan.write_text(CAN_USE)
    robot, update = tmp_path / "robot.rbk", tmp_path / "robot.update.rbk"
    assert _cli(data, "ingest", str(tmp_path / "f1.json")).exit_code == 0
    r = _cli(data, "export", "--program", str(plan), "--out", str(robot))
    assert r.exit_code == 0 and "at KB position 1" in r.output
    assert _cli(data, "ingest", str(tmp_path / "f2.json")).exit_code == 0
    r = _cli(data, "query", "--json", "--as-of", "1", "-f", str(plan))
    answer = json.loads(r.stdout)
    assert _handles(answer) == ["cup"] and answer["as_of"]["position"] == 1
    r = _cli(data, "query", "--json", "--graph", f"file:{robot}", "-f", str(plan))
    assert _handles(json.loads(r.stdout)) == ["cup"]
    r = _cli(data, "export", "--since", str(robot))
    assert r.exit_code == 0 and update.exists() and "from position 1" in r.output
    r = _cli(data, "export", "--apply", str(update), "--to", str(robot))
    assert r.exit_code == 0, r.output
    r = _cli(data, "query", "--json", "--graph", f"file:{robot}", "-f", str(plan))
    assert _handles(json.loads(r.stdout)) == ["cup", "plate"]
    fresh = tmp_path / "fresh.rbk"
    assert _cli(data, "export", "-f", str(plan), "-o", str(fresh)).exit_code == 0
    assert fresh.read_bytes() == robot.read_bytes()


def test_cli_errors_say_what_to_do(tmp_path: Path) -> None:
    data = tmp_path / "data"
    r = _cli(data, "query", "--as-of", "soon", "fetch (v)")
    assert r.exit_code == 3 and "ISO 8601" in r.output
    r = _cli(data, "query", "--graph", f"file:{tmp_path / 'none.rbk'}", "fetch (v)")
    assert r.exit_code == 4 and "robobrain export --program FILE" in r.output
    r = _cli(data, "export")
    assert r.exit_code == 2 and "--program FILE" in r.output
    (tmp_path / "bad.rbk").write_bytes(b"junk")
    r = _cli(data, "query", "--graph", f"file:{tmp_path / 'bad.rbk'}", "fetch (v)")
    assert r.exit_code == 3 and "not a readable zip archive" in r.output


def test_as_of_answers_neither_open_nor_close_gaps(client) -> None:
    """Gaps are the graph's now: a question empty in the past is no gap, and one answered in
    the past but empty now stays open."""
    plate = "fetch ({name: 'Human'}) -> ['CanUse'] -> ({name: 'plate'})"
    client.post("/rql", json={"program": plate, "as_of": 2})  # empty then (before the feed)
    assert client.get("/gaps").json()["open"] == 0
    client.post("/rql", json={"program": "fetch ({name: 'Robot'}) -> ['CanUse'] -> (v)"})
    [gap] = client.get("/gaps").json()["gaps"]
    _add_feed(client)
    client.post("/rql", json={"program": plate})  # answered now: no gap
    client.post("/rql", json={"program": gap["program"], "as_of": 1})
    assert [g["asked"] for g in client.get("/gaps").json()["gaps"]] == [gap["asked"]]


def test_get_export_as_of_is_the_export_of_that_moment(client) -> None:
    then = client.get("/export", params={"program": PAPER}).content
    _add_feed(client)
    resp = client.get("/export", params={"program": PAPER, "as_of": "2"})
    assert resp.headers["x-robobrain-position"] == "2" and resp.content == then
    body = assert_envelope(client.get("/export", params={"program": PAPER, "as_of": "x"}), 422)
    assert "ISO 8601" in body["message"]

