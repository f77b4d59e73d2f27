"""The HTTP API in-process (FastAPI TestClient) on a seeded store: every resource, auth,
limits, and the one error envelope."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient
from fixtures_api import ADMIN, KEYS, SEED_FEEDS, assert_envelope, seed, wait_status

from api.app import create_app
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature

PNG = b"\x89PNG\r\n\x1a\n\x00\x00\x00\rIHDR" + bytes(64)


# -- the error envelope ------------------------------------------------------------------------
def test_error_envelope_is_one_shape_everywhere(client: TestClient) -> None:
    assert_envelope(client.get("/no/such/endpoint"), 404, "not_found")
    assert_envelope(client.get("/nodes/no.such.node"), 404, "not_found")
    assert_envelope(client.get("/search"), 422, "validation_error")
    assert_envelope(client.get("/search", params={"q": "mug", "limit": 0}), 422)
    assert_envelope(client.delete("/healthz"), 405, "method_not_allowed")
    assert_envelope(client.post("/feeds", content=b"{not json"), 422, "invalid_feed")
    assert_envelope(client.post("/feedback", json={"verdict": "maybe"}), 422, "validation_error")
    assert_envelope(client.get("/feeds/nope"), 404, "not_found")
    assert_envelope(client.get("/media/not-a-key"), 400)
    assert_envelope(client.get("/nodes/human", params={"direction": "up"}), 422)


def test_validation_errors_name_the_field(client: TestClient) -> None:
    err = assert_envelope(client.post("/feedback", json={"target": {"handle": "cup"},
                                                         "verdict": "maybe"}), 422)
    assert any(d["path"] == "verdict" and d["in"] == "body" for d in err["details"])
    assert "verdict" in err["message"]


def test_500_shows_no_internals(api_settings: Settings, seeded_engine: Engine) -> None:
    app = create_app(api_settings, seeded_engine)

    @app.get("/boom")
    def boom() -> None:
        raise RuntimeError("secret path /etc/robobrain/token in a traceback")

    with TestClient(app, raise_server_exceptions=False) as c:
        err = assert_envelope(c.get("/boom"), 500, "internal_error")
    assert "secret" not in json.dumps(err) and "Traceback" not in json.dumps(err)
    assert err["details"]["incident"] in err["message"]


# -- health, stats -----------------------------------------------------------------------------
def test_health_and_ready(client: TestClient) -> None:
    assert client.get("/healthz").json() == {"status": "ok"}
    ready = client.get("/readyz").json()
    assert ready["status"] == "ready" and ready["builder"] is True
    assert ready["nodes"] == 10 + 121 and ready["queued"] == 0


def test_stats(client: TestClient) -> None:
    s = client.get("/stats").json()
    assert s["nodes"] == 131 and s["edges"] == 7 + 125
    assert s["edges_by_type"]["CanUse"] == 2
    assert s["nodes_by_source"] == {"hub-lab": 121, "kitchen-lab": 10}
    assert s["degree"]["max"] == 125


# -- feeds -------------------------------------------------------------------------------------
FEED = {"source": "partner", "nodes": [{"handle": "spoon", "name": "spoon", "type": "Object"},
                                       {"handle": "cup"}],
        "edges": [{"src": "spoon", "type": "HasLocation", "dst": "cup"}]}


def test_feed_accepted_then_applied(client: TestClient) -> None:
    r = client.post("/feeds", json=FEED)
    assert r.status_code == 202
    body = r.json()
    assert r.headers["location"] == f"/feeds/{body['id']}"
    assert body["ids"] == [body["id"]] and body["created"] == [True]
    wait_status(client, body["id"])
    node = client.get("/nodes/spoon").json()
    assert node["counts"]["out"] == {"HasLocation": 1}
    again = client.post("/feeds", json=FEED).json()
    assert again["id"] == body["id"] and again["created"] == [False]
    full = client.get(f"/feeds/{body['id']}", params={"body": True}).json()
    assert full["body"]["source"] == "partner" and full["kind"] == "feed"


def test_feed_json_lines_and_legacy(client: TestClient, legacy_example: dict) -> None:
    lines = "\n".join(json.dumps({"source": "jl", "nodes": [{"handle": f"jl{i}"}]})
                      for i in range(3))
    r = client.post("/feeds", content=lines, headers={"content-type": "application/x-ndjson"})
    assert r.status_code == 202 and len(r.json()["ids"]) == 3
    line_ids = r.json()["ids"]
    assert len(set(line_ids)) == 3  # one KB document per line
    for i, doc_id in enumerate(line_ids):
        doc = wait_status(client, doc_id)
        assert doc["meta"]["format"] == "native" and doc["source"] == "jl"
        assert client.get(f"/nodes/jl{i}").status_code == 200
    r = client.post("/feeds", json=legacy_example)
    assert r.status_code == 202
    doc = wait_status(client, r.json()["id"])
    assert doc["meta"]["format"] == "legacy"


def test_bad_feed_is_rejected_whole_with_field_paths(client: TestClient) -> None:
    before = client.get("/stats").json()["feeds"]
    bad = {"source": "x", "nodes": [{"handle": "a"}, {"name": ""}],
           "edges": [{"src": "a", "type": "CanUze", "dst": "zz"}]}
    err = assert_envelope(client.post("/feeds", json=bad), 422, "invalid_feed")
    paths = {i["path"] for i in err["details"]["issues"]}
    assert "nodes.1.name" in paths
    err = assert_envelope(client.post("/feeds", json={**FEED, "edges": [
        {"src": "spoon", "type": "CanUze", "dst": "cup"}]}), 422, "invalid_feed")
    assert err["details"]["issues"][0]["path"] == "edges.0.type"
    assert "CanUse" in err["details"]["issues"][0]["message"]
    jl = '{"source": "a", "nodes": [{"handle": "ok"}]}\n{"source": "a", "nodes": 3}\n'
    err = assert_envelope(client.post("/feeds", content=jl), 422, "invalid_feed")
    assert err["details"]["issues"][0]["line"] == 2
    assert_envelope(client.post("/feeds", content=b"\xff\xfe"), 400, "bad_request")
    assert client.get("/stats").json()["feeds"] == before  # nothing stored


def test_list_feeds(client: TestClient) -> None:
    docs = client.get("/feeds", params={"kind": "feed", "status": "applied"}).json()
    assert [d["source"] for d in docs["documents"]] == ["kitchen-lab", "hub-lab"]


# -- nodes -------------------------------------------------------------------------------------
def test_node_neighborhood(client: TestClient) -> None:
    r = client.get("/nodes/cup").json()
    assert r["node"]["name"] == "cup" and r["node"]["type"] == "Object"
    assert r["counts"] == {"out": {"IsTypeOf": 1, "HasAffordance": 1}, "in": {"CanUse": 1}}
    assert r["degree"] == 3 and r["page"]["total"] == 3 and r["page"]["next_offset"] is None
    assert set(r["neighbors"]) == {"human", "drinking_vessel.n.01", "drinking"}
    out = client.get("/nodes/cup", params={"direction": "out", "type": "IsTypeOf"}).json()
    assert [(e["src"], e["type"], e["dst"]) for e in out["edges"]] == [
        ("cup", "IsTypeOf", "drinking_vessel.n.01")]


def test_high_degree_node_is_paged(client: TestClient) -> None:
    seen: list[tuple[str, str, str]] = []
    offset: int | None = 0
    while offset is not None:
        page = client.get("/nodes/hub", params={"limit": 50, "offset": offset}).json()
        assert len(page["edges"]) <= 50
        assert page["counts"] == {"out": {"HasPart": 5}, "in": {"IsTypeOf": 120}}
        seen += [(e["src"], e["type"], e["dst"]) for e in page["edges"]]
        assert set(page["neighbors"]) == {e["src"] if e["dst"] == "hub" else e["dst"]
                                          for e in page["edges"]}
        offset = page["page"]["next_offset"]
    assert len(seen) == len(set(seen)) == 125
    assert_envelope(client.get("/nodes/hub", params={"limit": 501}), 422)


# -- search ------------------------------------------------------------------------------------
def test_search_exact_prefix_fuzzy(client: TestClient) -> None:
    hits = client.get("/search", params={"q": "mug"}).json()["hits"]
    assert {h["handle"] for h in hits if h["match"] == "exact"} == {"mug.n.01", "mug.n.04"}
    hits = client.get("/search", params={"q": "drink"}).json()["hits"]
    assert [h["handle"] for h in hits[:2]] == ["drinking", "drinking_vessel.n.01"]
    assert all(h["match"] == "prefix" for h in hits[:2])
    hits = client.get("/search", params={"q": "refrigertor"}).json()["hits"]
    assert hits[0]["handle"] == "refrigerator" and hits[0]["match"] == "fuzzy"
    hits = client.get("/search", params={"q": "Sweet_Tea"}).json()["hits"]
    assert hits[0]["handle"] == "sweet_tea" and hits[0]["match"] == "exact"
    typed = client.get("/search", params={"q": "mug", "type": "Object"}).json()
    assert typed["count"] == 0
    assert client.get("/search", params={"q": "zzzzqqq"}).json()["hits"] == []


def test_search_follows_the_graph(client: TestClient) -> None:
    r = client.post("/edits", json={"op": "add_node", "node": {"handle": "teapot",
                                                               "name": "teapot"}})
    assert r.status_code == 200
    assert client.get("/search", params={"q": "teapo"}).json()["hits"][0]["handle"] == "teapot"
    assert client.post("/edits", json={"op": "delete_node", "node": {"handle": "teapot"}}
                       ).status_code == 200
    hits = client.get("/search", params={"q": "teapot", "fuzzy": False}).json()["hits"]
    assert hits == []


# -- feedback and edits ------------------------------------------------------------------------
def test_approve_and_disapprove_move_beliefs(client: TestClient) -> None:
    edge = {"src": "human", "type": "CanUse", "dst": "cup"}
    before = next(e for e in client.get("/nodes/human").json()["edges"]
                  if e["dst"] == "cup")["belief"]
    r = client.post("/feedback", json={"target": edge, "verdict": "approve"})
    assert r.status_code == 200, r.text
    up = r.json()
    assert up["status"] == "applied" and up["edge"]["approvals"] == 1
    assert up["edge"]["belief"] > before
    again = client.post("/feedback", json={"target": edge, "verdict": "approve"}).json()
    assert again["id"] != up["id"] and again["edge"]["approvals"] == 2  # each one counts
    node = client.post("/feedback", json={"target": {"handle": "egg"},
                                          "verdict": "disapprove"}).json()
    assert node["node"]["disapprovals"] == 1 and node["node"]["belief"] < 0.6
    assert_envelope(client.post("/feedback", json={"target": {"handle": "nope"},
                                                   "verdict": "approve"}), 404, "not_found")
    assert_envelope(client.post("/feedback", json={"target": {**edge, "dst": "egg"},
                                                   "verdict": "approve"}), 404)
    assert_envelope(client.post("/feedback", json={"target": {**edge, "type": "CanUze"},
                                                   "verdict": "approve"}), 422)


def test_graph_edits_and_rebuild_replays_them(client: TestClient) -> None:
    add = {"op": "add_edge", "edge": {"src": "egg", "type": "HasLocation",
                                      "dst": "refrigerator"}}
    r = client.post("/edits", json=add).json()
    assert r["status"] == "applied" and r["edge"]["src"] == "egg"
    r = client.post("/edits", json={"op": "delete_edge", "edge": {
        "src": "human", "type": "CanUse", "dst": "mug.n.04"}}).json()
    assert r["status"] == "applied" and r["edge"] is None
    assert_envelope(client.post("/edits", json={"op": "delete_edge", "edge": {
        "src": "human", "type": "CanUse", "dst": "mug.n.04"}}), 404)
    assert_envelope(client.post("/edits", json={"op": "add_edge", "edge": {
        "src": "egg", "type": "CanUse", "dst": "nowhere"}}), 404)
    assert_envelope(client.post("/edits", json={"op": "delete_node"}), 422)
    client.post("/feedback", json={"target": {"handle": "egg"}, "verdict": "approve"})
    service = client.app.state.service
    live = graph_signature(service.engine.store)
    r = client.post("/admin/rebuild", headers=ADMIN)
    assert r.status_code == 200 and r.json()["nodes"] == 131
    assert graph_signature(service.engine.store) == live


# -- auth --------------------------------------------------------------------------------------
def test_roles(keyed_client: TestClient) -> None:
    c = keyed_client
    fb = {"target": {"handle": "cup"}, "verdict": "approve"}
    assert c.get("/nodes/cup").status_code == 200  # anonymous read
    assert_envelope(c.post("/feedback", json=fb), 401, "unauthorized")
    assert_envelope(c.post("/feedback", json=fb, headers={"X-API-Key": "read-key"}), 403,
                    "forbidden")
    assert_envelope(c.get("/nodes/cup", headers={"X-API-Key": "wrong"}), 401)
    r = c.post("/feedback", json=fb, headers={"X-API-Key": "contrib-key"})
    assert r.status_code == 200 and r.json()["node"]["approvals"] == 1
    r = c.post("/feedback", json=fb, headers={"Authorization": "Bearer contrib-key"})
    assert r.status_code == 200
    doc = c.get(f"/feeds/{r.json()['id']}", params={"body": True}).json()
    assert doc["body"]["user"].startswith("key-") and "contrib" not in doc["body"]["user"]
    assert_envelope(c.post("/feeds", json=FEED, headers={"X-API-Key": "read-key"}), 403)
    assert_envelope(c.post("/admin/rebuild", headers={"X-API-Key": "contrib-key"}), 403)
    assert_envelope(c.get("/admin/trust"), 401)
    before = c.get("/nodes/egg").json()["node"]["belief"]
    r = c.put("/admin/trust/kitchen-lab", json={"trust": 0.9},
              headers={"X-API-Key": "admin-key"})
    assert r.status_code == 200 and r.json()["trust"] == {"kitchen-lab": 0.9}
    assert c.get("/nodes/egg").json()["node"]["belief"] > before  # recomputed
    assert c.get("/nodes/spoke001").json()["node"]["belief"] == 0.6  # another source


def test_anonymous_none_and_production_settings(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "d", starter_knowledge="none", api_keys=KEYS,
                        anonymous_role="none")
    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        assert_envelope(c.get("/search", params={"q": "x"}), 401)
        assert c.get("/search", params={"q": "x"}, headers={"X-API-Key": "read-key"}
                     ).status_code == 200
        assert c.get("/healthz").status_code == 200
    assert Settings(api_keys={}, host="0.0.0.0").effective_anonymous_role == "read"
    assert Settings(api_keys={}).effective_anonymous_role == "contribute"
    with pytest.raises(ValueError, match="production"):
        Settings(environment="production")
    with pytest.raises(ValueError, match="production"):
        Settings(environment="production", api_keys=KEYS, anonymous_role="contribute")


# -- limits, CORS ------------------------------------------------------------------------------
def test_request_size_limit(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "d", starter_knowledge="none",
                        max_request_bytes=2048, media_max_bytes=4096)
    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        big = {"source": "x", "nodes": [{"handle": f"n{i}"} for i in range(500)]}
        assert_envelope(c.post("/feeds", json=big), 413, "payload_too_large")

        def chunked():
            yield json.dumps(big).encode()

        assert_envelope(c.post("/feeds", content=chunked()), 413, "payload_too_large")
        rql_body = json.dumps({"program": "1", "params": {"pad": "x" * 4000}}).encode()
        assert_envelope(c.post("/rql", content=rql_body, headers={
            "content-type": "application/json"}), 413, "payload_too_large")
        assert_envelope(c.post("/rql", content=(rql_body[i:i + 512] for i in range(
            0, len(rql_body), 512)), headers={"content-type": "application/json"}), 413,
            "payload_too_large")
        r = c.post("/media", files={"file": ("big.bin", bytes(5000))})
        assert_envelope(r, 413, "payload_too_large")
        assert c.post("/media", files={"file": ("ok.bin", bytes(3000))}).status_code == 201
        assert c.get("/stats").json()["feeds"] == {}


def test_cors(tmp_path: Path) -> None:
    settings = Settings(data_dir=tmp_path / "d", starter_knowledge="none",
                        cors_origins=["http://viz.example"])
    with TestClient(create_app(settings)) as c:
        r = c.options("/search", headers={"Origin": "http://viz.example",
                                          "Access-Control-Request-Method": "GET"})
        assert r.headers["access-control-allow-origin"] == "http://viz.example"
        r = c.get("/healthz", headers={"Origin": "http://evil.example"})
        assert "access-control-allow-origin" not in r.headers


# -- media -------------------------------------------------------------------------------------
def test_media_upload_and_download(client: TestClient) -> None:
    r = client.post("/media", files={"file": ("mug.png", PNG, "application/octet-stream")})
    assert r.status_code == 201, r.text
    obj = r.json()
    assert obj["key"] == hashlib.sha256(PNG).hexdigest() and obj["mime"] == "image/png"
    got = client.get(obj["url"])
    assert got.content == PNG and got.headers["content-type"] == "image/png"
    assert got.headers["etag"] == f'"{obj["key"]}"'
    assert client.post("/media", files={"file": ("again.png", PNG)}).json()["key"] == obj["key"]
    assert_envelope(client.get("/media/" + "0" * 64), 404, "not_found")
    assert_envelope(client.post("/media", files={"file": ("x", b"abc")},
                                data={"mime": "not a mime"}), 400)
    # a feed can reference the uploaded media by key
    feed = {"source": "cam", "nodes": [{"handle": "mug.n.04", "media": [{"key": obj["key"]}]}]}
    wait_status(client, client.post("/feeds", json=feed).json()["id"])
    assert client.get("/nodes/mug.n.04").json()["node"]["media"] == [obj["key"]]


# -- saved definitions -------------------------------------------------------------------------
def test_definitions_library(client: TestClient) -> None:
    src = "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)"
    r = client.put("/definitions/affordances", json={"source": src})
    assert r.status_code == 200, r.text
    d = r.json()
    assert d["name"] == "affordances" and d["params"] == ["n"] and d["user"] == "anonymous"
    lib = client.get("/definitions").json()
    assert [x["name"] for x in lib["definitions"]] == ["affordances"]
    assert_envelope(client.put("/definitions/other", json={"source": src}), 422)
    assert_envelope(client.put("/definitions/x", json={"source": "not a definition"}), 422)
    assert_envelope(client.put("/definitions/bad-name", json={"source": src}), 422)
    src2 = "affordances n := fetch({handle: n}) -> ['HasAffordance'] -> (v)"
    assert client.put("/definitions/affordances", json={"source": src2}).json()["source"] == src2
    hist = client.get("/definitions/affordances/history").json()
    assert [h["source"] for h in hist] == [src, src2]
    assert client.delete("/definitions/affordances").status_code == 204
    assert_envelope(client.get("/definitions/affordances"), 404)
    assert_envelope(client.delete("/definitions/affordances"), 404)


def test_definitions_survive_rebuild_and_restart(api_settings: Settings) -> None:
    eng = Engine(api_settings)
    seed(eng)
    src = "users n := fetch({name: n}) -> ['CanUse'] -> (v)"
    with TestClient(create_app(api_settings, eng)) as c:
        assert c.put("/definitions/users", json={"source": src}).status_code == 200
        assert c.post("/admin/rebuild", headers=ADMIN).status_code == 200
    eng.close()
    with TestClient(create_app(api_settings)) as c:
        assert c.get("/definitions/users").json()["source"] == src


# -- OpenAPI -----------------------------------------------------------------------------------
def test_openapi_is_complete(client: TestClient) -> None:
    spec = client.get("/openapi.json").json()
    paths = spec["paths"]
    for path in ("/rql", "/feeds", "/feeds/{doc_id}", "/feedback", "/edits",
                 "/nodes/{handle}", "/search", "/media", "/media/{key}", "/stats", "/healthz",
                 "/readyz", "/definitions", "/definitions/{name}", "/admin/rebuild"):
        assert path in paths, path
    for path, ops in paths.items():
        for method, op in ops.items():
            assert op.get("summary"), (method, path)
            assert op.get("responses"), (method, path)
            body = op.get("requestBody", {}).get("content", {}).get("application/json")
            if body is not None:
                schema = body.get("schema", {})
                ref = schema.get("$ref", "").rsplit("/", 1)[-1]
                has_example = ("example" in body or "examples" in body
                               or "examples" in spec["components"]["schemas"].get(ref, {}))
                assert has_example, (method, path)
    assert "Feed" in spec["components"]["schemas"]
    assert "ErrorEnvelope" in spec["components"]["schemas"]
    schemes = spec["components"]["securitySchemes"]
    assert {"APIKeyHeader", "HTTPBearer"} <= set(schemes)


def test_seed_feeds_are_valid() -> None:
    from ingest.parser import validate

    for feed in SEED_FEEDS:
        validate(feed)


def test_external_worker_applies_and_the_api_follows(tmp_path: Path) -> None:
    """builder_mode 'external': the API only queues; `robobrain worker` applies; the API
    replays what it applied."""
    from typer.testing import CliRunner

    from api.cli import app as cli

    settings = Settings(data_dir=tmp_path / "ext", starter_knowledge="none",
                        builder_mode="external", sync_interval_s=0.05, apply_wait_s=0.2)
    with TestClient(create_app(settings), raise_server_exceptions=False) as c:
        assert c.get("/readyz").json()["builder"] is False
        doc = c.post("/feeds", json=FEED).json()
        import time

        time.sleep(0.2)
        assert c.get(f"/feeds/{doc['id']}").json()["status"] == "queued"
        assert c.get("/nodes/spoon").status_code == 404
        r = c.post("/edits", json={"op": "add_node", "node": {"handle": "fork"}})
        assert r.status_code == 202 and r.json()["status"] == "queued"  # not applied in time
        result = CliRunner().invoke(cli, ["--data-dir", str(settings.data_dir), "worker"])
        assert result.exit_code == 0, result.output
        wait_status(c, doc["id"])
        for _ in range(100):
            if c.get("/nodes/fork").status_code == 200:
                break
            time.sleep(0.05)
        assert c.get("/nodes/spoon").json()["counts"]["out"] == {"HasLocation": 1}
        assert c.get("/nodes/fork").status_code == 200
        assert c.get("/search", params={"q": "spoon"}).json()["hits"][0]["handle"] == "spoon"


def test_stats_bulk_degrees_match_graph_stats(client: TestClient) -> None:
    from api.cli import graph_stats
    from api.routers.stats import compute_stats

    service = client.app.state.service
    r = client.post("/edits", json={"op": "add_edge", "edge": {"src": "hub", "type": "SimilarTo",
                                                               "dst": "hub"}})
    assert r.status_code == 200  # a self-loop: counted once, as the store's degree does
    assert compute_stats(service) == graph_stats(service.engine)
    s = client.get("/stats", params={"fresh": True}).json()
    assert s["degree"]["max"] == 126 and s["edges"] == 133


def test_small_writes_do_not_rewrite_the_snapshot(api_settings: Settings) -> None:
    """A snapshot is a cache of the KB: not rewritten per feedback (seconds on WordNet), but
    on shutdown, and a restart from it plus the KB gives the same graph."""
    eng = Engine(api_settings)
    seed(eng)
    snap = eng.snapshot_path
    before = snap.stat().st_mtime_ns
    with TestClient(create_app(api_settings, eng)) as c:
        for _ in range(3):
            assert c.post("/feedback", json={"target": {"handle": "egg"},
                                             "verdict": "approve"}).status_code == 200
        assert snap.stat().st_mtime_ns == before
        live = graph_signature(eng.store)
    assert snap.stat().st_mtime_ns != before  # written at shutdown
    eng.close()
    again = Engine(api_settings)
    try:
        assert again.loaded["from"] == "snapshot" and again.loaded["replayed"] == 0
        assert graph_signature(again.store) == live
    finally:
        again.close()


def test_a_handed_over_engine_is_not_replayed_twice(api_settings: Settings) -> None:
    eng = Engine(api_settings)
    seed(eng)
    eng.kb.submit("feedback", {"target": {"handle": "egg"}, "verdict": "approve", "user": "t",
                               "nonce": "1"}, source="user:t")
    eng.drain()
    try:
        with TestClient(create_app(api_settings, eng)) as c:
            assert c.get("/nodes/egg").json()["node"]["approvals"] == 1
    finally:
        eng.close()


def test_docs_cover_every_endpoint_and_service_setting(client: TestClient) -> None:
    doc = (Path(__file__).parent.parent / "docs" / "api.md").read_text()
    spec = client.get("/openapi.json").json()
    ours = [p for p in spec["paths"] if not p.startswith("/graph/")]  # docs of the visualizer
    for path in ours:
        stem = path.split("{")[0].rstrip("/") or path
        assert stem in doc, f"docs/api.md does not mention {path}"
    for name in ("host", "port", "workers", "starter_knowledge", "starter_wordnet_limit",
                 "environment", "api_keys", "anonymous_role", "cors_origins",
                 "max_request_bytes", "media_max_bytes", "builder_mode", "sync_interval_s",
                 "apply_wait_s"):
        assert f"ROBOBRAIN_{name.upper()}" in doc, name
        assert Settings.model_fields[name].description, name


def test_a_feed_the_builder_rejects_says_why(client: TestClient) -> None:
    feed = {"source": "lab", "nodes": [{"handle": "odd", "type": "not camel case"}]}
    refused = client.post("/feeds", json=feed)  # the input policy: refused at submission
    assert refused.status_code == 422 and "CamelCase" in refused.text
    assert all(d["source"] != "lab" for d in client.get("/feeds").json()["documents"])
    # The same feed reaching the KB by another path: the builder rejects it and says why.
    service = client.app.state.service
    sub = service.engine.kb.submit("feed", feed, source="lab")
    service.notify()
    r = client.get(f"/feeds/{sub.id}")
    doc = wait_status(client, r.json()["id"], "rejected")
    assert "CamelCase" in doc["reason"]
    assert client.get("/nodes/odd").status_code == 404
    listed = client.get("/feeds", params={"status": "rejected"}).json()["documents"]
    assert [d["id"] for d in listed] == [r.json()["id"]]
