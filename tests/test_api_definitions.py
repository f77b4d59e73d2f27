"""Saved definitions hold exactly one definition each (issue 16, item 5): a source cannot
smuggle other names into every program's scope, and a program's own definition replaces a
saved one of the same name."""

from __future__ import annotations

import sqlite3
import time
from typing import Any

from fastapi.testclient import TestClient
from fixtures_api import assert_envelope

from engine.settings import Settings

PAPER = ("objects := fetch({name: 'Human'}) -> ['CanUse'] -> (v)\n"
         "affordances n := fetch({name: n}) -> ['HasAffordance'] -> (v)\n"
         "map(\\u -> affordances u.name) objects")


def rql(client: TestClient, program: str, **kw: Any) -> Any:
    return client.post("/rql", json={"program": program, **kw})


def test_a_source_with_two_definitions_is_refused(client: TestClient) -> None:
    err = assert_envelope(client.put("/definitions/innocent",
                                     json={"source": "innocent := 1\nobjects := 5"}), 422)
    assert "exactly one" in err["message"] and "objects" in err["message"]
    assert client.get("/definitions").json()["definitions"] == []
    # the paper's program, which defines objects itself, still runs
    r = rql(client, PAPER)
    assert r.status_code == 200, r.text
    assert [[n["handle"] for n in xs] for xs in r.json()["result"]] == [["drinking"], []]
    assert_envelope(client.delete("/definitions/objects"), 404)


def test_other_smuggling_shapes_are_refused(client: TestClient) -> None:
    for source in ("innocent := 1; objects := 5",          # one line, two statements
                   "innocent := 1\n  objects := 5",          # indented second statement
                   "innocent := 1\nfetch (v)",               # a trailing expression
                   "fetch (v)",                              # no definition at all
                   "innocent := (1"):                        # does not parse
        r = client.put("/definitions/innocent", json={"source": source})
        assert r.status_code in (400, 422), (source, r.text)
        assert r.json()["error"]["message"]
    assert client.get("/definitions").json()["definitions"] == []


def test_a_program_defining_a_saved_name_replaces_it(client: TestClient) -> None:
    saved = "objects := fetch({name: 'Human'}) -> ['IsTypeOf'] -> (v)"
    assert client.put("/definitions/objects", json={"source": saved}).status_code == 200
    r = rql(client, PAPER)
    assert r.status_code == 200, r.text
    assert [[n["handle"] for n in xs] for xs in r.json()["result"]] == [["drinking"], []]
    assert client.delete("/definitions/objects").status_code == 204


def test_a_smuggling_row_saved_before_the_check_is_left_out(
        client: TestClient, api_settings: Settings) -> None:
    """Data dirs written before the check may hold such a row: it must not define anything."""
    db = sqlite3.connect(api_settings.data_dir / "kb.sqlite")
    db.execute("INSERT INTO rql_definitions (name, source, user, at) VALUES (?, ?, ?, ?)",
               ("innocent", "innocent := 1\nobjects := 5", "old", time.time()))
    db.commit()
    db.close()
    assert client.get("/definitions").json()["definitions"] == []
    assert rql(client, PAPER).status_code == 200
