"""Golden queries through the API (issue 18, item 2): mark a saved definition golden, a feed
that changes its answer is held with the reason in the feed status, an admin approves it."""

from __future__ import annotations

import time
from typing import Any

import pytest
from fastapi.testclient import TestClient
from fixtures_api import ADMIN, assert_envelope

USES = "uses n := fetch ({handle: n}) -['CanUse']-> (v)"
SPOON = {"source": "cutlery-lab", "nodes": [{"handle": "human"}, {"handle": "spoon"}],
         "edges": [{"src": "human", "type": "CanUse", "dst": "spoon"}]}


def settled(client: TestClient, doc_id: str) -> dict[str, Any]:
    for _ in range(300):
        doc = client.get(f"/feeds/{doc_id}").json()
        if doc["status"] != "queued":
            return doc
        time.sleep(0.02)
    raise AssertionError(f"{doc_id} still queued")


def uses_of_human(client: TestClient) -> list[str]:
    r = client.post("/rql", json={"program": "uses 'human'"})
    assert r.status_code == 200, r.text
    return sorted(n["handle"] for n in r.json()["result"])


def test_a_held_feed_shows_why_and_an_admin_approves_it(client: TestClient) -> None:
    assert client.put("/definitions/uses", json={"source": USES}).status_code == 200
    r = client.put("/golden/human_uses", json={"definition": "uses", "args": ["human"]})
    assert r.status_code == 200, r.text
    g = r.json()
    assert g["holds"] and g["expect"] == {"equals": ["cup", "mug.n.04"]} and g["fails"] == []
    assert g["params"] == {"golden_n": "human"} and "$golden_n" in g["program"]

    doc_id = client.post("/feeds", json=SPOON).json()["id"]
    doc = settled(client, doc_id)
    assert doc["status"] == "held"
    assert doc["reason"] == ("golden 'human_uses' broke: equals: lost nothing, gained "
                             "['spoon']")
    assert [d["id"] for d in client.get("/feeds", params={"status": "held"}).json()
            ["documents"]] == [doc_id]
    holds = client.get("/golden/holds").json()["holds"]
    assert [(h["doc_id"], h["goldens"], h["status"]) for h in holds] == [
        (doc_id, ["human_uses"], "held")]
    assert uses_of_human(client) == ["cup", "mug.n.04"]
    assert client.get("/golden").json()["held"] == 1

    assert_envelope(client.post(f"/feeds/{doc_id}/approve"), 401)  # anonymous contributes
    assert_envelope(client.post("/feeds/nope/approve", headers=ADMIN), 404)
    r = client.post(f"/feeds/{doc_id}/approve", headers=ADMIN)
    assert r.status_code == 200, r.text
    assert r.json()["released"] == "approved" and r.json()["status"] == "applied"
    assert settled(client, doc_id)["status"] == "applied"
    assert uses_of_human(client) == ["cup", "mug.n.04", "spoon"]
    assert_envelope(client.post(f"/feeds/{doc_id}/approve", headers=ADMIN), 409, "conflict")
    # the golden query now fails (its answer moved with the approval): it holds nothing back
    assert client.get("/golden").json()["golden"][0]["holds"] is False


def test_replacing_or_retiring_a_golden_query_takes_an_admin(client: TestClient) -> None:
    client.put("/definitions/uses", json={"source": USES})
    assert client.put("/golden/g", json={"definition": "uses", "args": ["human"],
                                         "expect": {"contains": "cup"}}).status_code == 200
    assert_envelope(client.put("/golden/g", json={"definition": "uses", "args": ["human"]}),
                    403)
    r = client.put("/golden/g", headers=ADMIN,
                   json={"definition": "uses", "args": ["human"], "expect": {"at_least": 2}})
    assert r.status_code == 200 and r.json()["expect"] == {"at_least": 2}
    assert_envelope(client.delete("/golden/g"), 401)
    assert client.delete("/golden/g", headers=ADMIN).status_code == 204
    assert client.get("/golden").json()["golden"] == []
    assert_envelope(client.delete("/golden/g", headers=ADMIN), 404)


def test_bad_golden_requests_say_what_to_fix_and_store_nothing(client: TestClient) -> None:
    client.put("/definitions/uses", json={"source": USES})
    err = assert_envelope(client.put("/golden/x", json={"definition": "nothing"}), 404)
    assert "no saved definition 'nothing'" in err["message"]
    err = assert_envelope(client.put("/golden/x", json={"definition": "uses"}), 422)
    assert "takes 1 argument(s) (n), got 0" in err["message"]
    err = assert_envelope(client.put("/golden/x", json={"definition": "uses", "args": ["human"],
                                                        "expect": {"most": 1}}), 422)
    assert "unknown predicate 'most'" in err["message"]
    assert_envelope(client.put("/golden/x", json={"definition": "uses", "args": [1, 2]}), 422)
    assert client.get("/golden").json()["golden"] == []
    assert client.get("/feeds", params={"kind": "feed", "status": "held"}).json()[
        "documents"] == []


def test_a_golden_query_freezes_only_the_definitions_it_uses(client: TestClient) -> None:
    for name, src in [("users", "users := fetch ({handle: 'human'}) -['CanUse']-> (v)"),
                      ("named", "named := map(\\v -> v.name) users"),
                      ("other", "other := fetch ({handle: 'egg'}) -['HasAttribute']-> (v)")]:
        assert client.put(f"/definitions/{name}", json={"source": src}).status_code == 200
    g = client.put("/golden/names", json={"definition": "named"}).json()
    assert g["program"].splitlines() == [
        "users := fetch ({handle: 'human'}) -['CanUse']-> (v)",
        "named := map(\\v -> v.name) users", "named"]
    assert g["expect"] == {"equals": ["cup", "mug"]} and g["holds"]
    # editing or deleting a definition it does not use changes nothing it checks
    assert client.delete("/definitions/other").status_code == 204
    assert client.get("/golden").json()["golden"][0]["holds"] is True


def test_the_number_of_golden_queries_is_bounded(client: TestClient,
                                                 monkeypatch: pytest.MonkeyPatch) -> None:
    from api.routers import golden as golden_router

    monkeypatch.setattr(golden_router, "MAX_GOLDEN", 2)
    client.put("/definitions/uses", json={"source": USES})
    for name in ("a", "b"):
        assert client.put(f"/golden/{name}", json={"definition": "uses",
                                                   "args": ["human"]}).status_code == 200
    err = assert_envelope(client.put("/golden/c", json={"definition": "uses",
                                                        "args": ["human"]}), 409, "conflict")
    assert "there are 2 golden queries already" in err["message"]
    r = client.put("/golden/a", headers=ADMIN, json={"definition": "uses", "args": ["egg"]})
    assert r.status_code == 200  # replacing one is not adding one
