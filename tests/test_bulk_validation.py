"""Feeds posted to the API (``POST /feeds``) and given to ``robobrain ingest FILE`` take the
bulk validation (ingest/bulk.py) when they are well formed, and the schema, field by field,
otherwise: the same document is stored either way (body, id, meta), and a bad feed gets the
same error words either way and changes nothing."""

from __future__ import annotations

import hashlib
import hmac
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import orjson
import pytest
from fastapi.testclient import TestClient
from typer.testing import CliRunner

from api.cli import EXIT_INVALID, app
from api.routers.feeds import parse_body
from engine.kb import KB, SEAL, Submitted, canonical_json, document_id, encode, seal_of
from engine.kb_protocol import KBProtocol, open_kb
from ingest.errors import FeedError
from ingest.parser import feed_body, parse_text, submit_feeds, validate

GOOD: dict[str, Any] = {
    "source": "partner", "source_version": "2", "feed_type": "Object Affordance",
    "props": {"run": 7, "scores": [0.5, 1.25]},
    "nodes": [{"handle": "spoon", "name": "spoon", "type": "Object", "context": ["kitchen"],
               "props": {"material": "steel", "grams": 41}},
              {"handle": "cup"},
              {"ref": "r1", "name": "coffee mug", "type": "Object"}],
    "edges": [{"src": "spoon", "type": "HasLocation", "dst": "cup"},
              {"src": "r1", "type": "IsTypeOf", "dst": "cup", "props": {"w": 0.8}}],
}
# Well formed, but the schema normalizes it (spaces in a handle, a doubled space in a name):
# the bulk path leaves it to the schema, and the result is the same.
NORMALIZED: dict[str, Any] = {
    "source": "partner", "nodes": [{"handle": " mug  n 04 ", "name": "big  mug"},
                                   {"handle": "cup"}],
    "edges": [{"src": "mug_n_04", "type": "IsTypeOf", "dst": "cup"}],
}
BAD: list[dict[str, Any]] = [
    {**GOOD, "edges": [{"src": "spoon", "type": "CanUze", "dst": "cup"}]},
    {**GOOD, "nodes": [*GOOD["nodes"], {"name": ""}]},
    {**GOOD, "edges": [{"src": "spoon", "type": "IsTypeOf", "dst": "nowhere"}]},
    {**GOOD, "props": {"x": float("inf")}},
    {"source": "partner", "nodes": [{"handle": "a", "colour": "red"}]},
    {**GOOD, "props": {"x": 2**64}},  # past 64 bits: the serializer's check
    {**GOOD, "nodes": [*GOOD["nodes"], {"handle": "b\ud800"}]},  # a lone surrogate
]


def schema_document(tmp_path: Path, feed: dict[str, Any]) -> tuple[str, dict, dict]:
    """(id, body, meta without the seal) of ``feed`` stored through the schema path."""
    kb = KB(tmp_path / "schema" / "kb.sqlite")
    try:
        [sub] = submit_feeds(kb, parse_text(json.dumps(feed), bulk=False))
        doc = kb.get(sub.id)
        assert doc is not None
        return doc.id, doc.body, {k: v for k, v in doc.meta.items() if k != SEAL}
    finally:
        kb.close()


def test_a_well_formed_feed_is_checked_in_bulk_and_valid_by_the_schema():
    [parsed] = parse_text(json.dumps(GOOD))
    assert parsed.encoded is not None  # the bulk path: no model made
    assert parsed.encoded.body == feed_body(validate(GOOD))
    assert parsed.feed == validate(GOOD)  # the model, on demand, equals the schema's
    [reference] = parse_text(json.dumps(GOOD), bulk=False)
    assert reference.encoded is None
    assert parse_text(json.dumps(NORMALIZED))[0].encoded is None  # the schema normalizes it


def test_the_api_route_parses_well_formed_feeds_in_bulk():
    [parsed] = parse_body(orjson.dumps(GOOD))
    assert parsed.encoded is not None
    assert parse_body(orjson.dumps(NORMALIZED))[0].encoded is None


@pytest.mark.parametrize("feed", [GOOD, NORMALIZED], ids=["bulk", "schema-normalized"])
def test_post_feeds_stores_what_the_schema_path_stores(client: TestClient, tmp_path, feed):
    r = client.post("/feeds", json=feed)
    assert r.status_code == 202, r.text
    doc = client.get(f"/feeds/{r.json()['id']}", params={"body": True}).json()
    ref_id, ref_body, ref_meta = schema_document(tmp_path, feed)
    assert doc["id"] == ref_id and doc["body"] == ref_body
    assert {k: v for k, v in doc["meta"].items() if k != SEAL} == ref_meta
    again = client.post("/feeds", json=feed).json()  # idempotent on either path
    assert again["ids"] == [ref_id] and again["created"] == [False]


@pytest.mark.parametrize("feed", BAD, ids=["edge-type", "empty-name", "dangling", "inf",
                                           "unknown-field", "int-past-64-bits",
                                           "lone-surrogate"])
def test_a_bad_feed_gets_the_schema_error_words_and_changes_nothing(client: TestClient, feed):
    text = json.dumps(feed)
    with pytest.raises(FeedError) as reference:
        parse_text(text, filename="request body", bulk=False)
    with pytest.raises(FeedError) as bulk:
        parse_text(text, filename="request body")
    assert str(bulk.value) == str(reference.value)
    before = client.get("/stats").json()["feeds"]
    r = client.post("/feeds", content=text, headers={"content-type": "application/json"})
    assert r.status_code == 422
    err = r.json()["error"]
    assert err["message"] == str(reference.value)
    assert err["details"]["issues"] == [i.to_dict() for i in reference.value.issues]
    assert client.get("/stats").json()["feeds"] == before  # nothing stored


def test_robobrain_ingest_file_stores_what_the_schema_path_stores(tmp_path):
    data = tmp_path / "data"
    path = tmp_path / "feeds.jsonl"
    path.write_text("\n".join(json.dumps(f) for f in (GOOD, NORMALIZED)))
    runner = CliRunner()
    result = runner.invoke(app, ["--data-dir", str(data), "ingest", str(path), "--no-apply"],
                           catch_exceptions=False)
    assert result.exit_code == 0, result.output
    kb = KB(data / "kb.sqlite")
    try:
        docs = kb.list_documents()
    finally:
        kb.close()
    for feed, doc in zip((GOOD, NORMALIZED), docs, strict=True):
        ref_id, ref_body, ref_meta = schema_document(tmp_path / doc.id, feed)
        assert (doc.id, doc.body) == (ref_id, ref_body)
        assert {k: v for k, v in doc.meta.items() if k != SEAL} == ref_meta
    bad = tmp_path / "bad.json"
    bad.write_text(json.dumps(BAD[0]))
    result = runner.invoke(app, ["--data-dir", str(data), "ingest", str(bad)],
                           catch_exceptions=False)
    assert result.exit_code == EXIT_INVALID and "did you mean 'CanUse'" in result.stderr


@pytest.fixture(params=["sqlite", "postgresql"])
def any_kb(request: pytest.FixtureRequest, tmp_path: Path) -> Iterator[KBProtocol]:
    url = "sqlite" if request.param == "sqlite" else request.getfixturevalue("postgres_url")
    kb = open_kb(url, tmp_path / "data")
    yield kb
    kb.close()


def test_an_encoded_body_is_the_same_document_as_its_dict(any_kb: KBProtocol):
    body = {"source": "t", "props": {"b": 1, "a": "\u00e9"}, "nodes": [{"handle": "n1",
                                                                       "ref": "n1"}]}
    encoded = encode(body)
    assert encoded.text == canonical_json(body)
    [first] = any_kb.submit_many([("feed", encoded, "t", None, None)], seal=True)
    # the content address and the seal are those of "kind\ntext", as before the text was
    # hashed without joining it
    text = canonical_json(body)
    assert first.created and first.id == document_id("feed", body) == hashlib.sha256(
        f"feed\n{text}".encode()).hexdigest()[:32]
    [again] = any_kb.submit_many([("feed", body, "t", None, None)], seal=True)
    assert again == Submitted(first.id, False)  # one document, whichever form it came in
    doc = any_kb.get(first.id)
    assert doc is not None and doc.body == body and any_kb.sealed(doc)


def test_the_seal_is_the_hmac_of_kind_and_text():
    key, text = b"k" * 32, canonical_json({"source": "t", "x": "\u00e9" * 3})
    assert seal_of(key, "feed", text) == hmac.new(key, f"feed\n{text}".encode(),
                                                  hashlib.sha256).hexdigest()
