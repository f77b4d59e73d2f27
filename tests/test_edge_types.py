"""The edge-type registry as KB data (issue 9, section 3): an ``edge_type`` document registers
a type, rebuild and a snapshot start replay it, a feed is checked against the registry as it
stood at the feed's position, and an unknown type's error names the closest type and the
command that registers it."""

from __future__ import annotations

import itertools
from typing import Any

import pytest

from engine.edge_types import EdgeTypeError, registration
from engine.model import (
    BUILTIN_EDGE_TYPES,
    LEGACY_EDGE_TYPES,
    EdgeTypes,
    UnknownEdgeType,
    edge_type_known,
    legacy_edge_type,
)
from engine.runtime import Engine

_nonce = itertools.count()


def feed(type_: str, version: str = "1") -> dict[str, Any]:
    return {"source": "planit", "source_version": version,
            "nodes": [{"handle": "watching"}, {"handle": "planit.watching@1"}],
            "edges": [{"src": "watching", "type": type_, "dst": "planit.watching@1"}]}


def register(engine: Engine, name: str, description: str = "src has the weights dst") -> str:
    body = registration(name, description, user="admin", nonce=str(next(_nonce)))
    return engine.kb.submit("edge_type", body, source="admin").id


def test_feed_is_checked_at_its_position_in_the_kb(engine):
    before = engine.kb.submit("feed", feed("HasWeightsT1"), source="planit").id
    reg = register(engine, "HasWeightsT1")
    after = engine.kb.submit("feed", feed("HasWeightsT1", "2"), source="planit").id
    engine.drain()
    got = {d: engine.kb.get(d) for d in (before, reg, after)}
    assert got[before].status == "rejected"
    assert "unknown edge type 'HasWeightsT1'" in got[before].reason
    assert "robobrain types add HasWeightsT1 --description" in got[before].reason
    assert got[reg].status == "applied" and got[after].status == "applied"
    assert engine.store.count_edges() == 1
    assert engine.builder.edge_types.describe("HasWeightsT1") == "src has the weights dst"
    engine.rebuild()  # replays the registration, in order: the same outcome
    assert engine.store.count_edges() == 1
    assert engine.builder.edge_types.known("HasWeightsT1")


def test_snapshot_start_knows_the_registered_types(settings):
    one = Engine(settings)
    register(one, "HasWeightsT2")
    one.drain()
    one.close()
    two = Engine(settings)
    assert two.loaded["from"] == "snapshot"
    doc = two.kb.submit("feed", feed("HasWeightsT2"), source="planit").id
    two.drain()
    assert two.kb.get(doc).status == "applied", two.kb.get(doc).reason
    two.close()


@pytest.mark.parametrize("name, description, message", [
    ("has_weights", "x", "must be CamelCase"),
    ("HasPart", "x", "is built in"),
    ("HasWeightsT3", " ", "needs a description"),
    ("HasWeightsT3", "x" * 501, "at most 500"),
])
def test_bad_registration_is_refused(name, description, message):
    with pytest.raises(EdgeTypeError, match=message):
        registration(name, description, user="admin", nonce="1")


def test_bad_registration_in_the_kb_is_rejected_by_the_builder(engine):
    doc = engine.kb.submit("edge_type", {"name": "bad name", "description": "d"},
                           source="admin").id
    engine.drain()
    got = engine.kb.get(doc)
    assert got.status == "rejected" and "CamelCase" in got.reason


def test_registry_lookup_and_unknown_type_message():
    reg = EdgeTypes()
    assert edge_type_known("HasPart", reg) and not edge_type_known("HasWeightsT4", reg)
    reg.register("HasWeightsT4", "d")
    assert edge_type_known("HasWeightsT4", reg) and edge_type_known("HasWeightsT4")
    assert not edge_type_known("HasWeightsT4", EdgeTypes())  # another KB position
    with pytest.raises(UnknownEdgeType) as info:
        reg.check("CanUsee")
    assert info.value.suggestion == "CanUse"
    assert info.value.register_command == "robobrain types add CanUsee --description '...'"


# Every edge type the original client listed (RoboBrainCode/Client batchUpload.py --help) and
# the aliases the original feeds used, with the registered type each one maps to.
ORIGINAL_CLIENT_TYPES = {
    "is_type_of": "IsTypeOf", "has_appearance": "HasAppearance", "has_3dshape": "Has3DShape",
    "has_part": "HasPart", "can_perform_action": "CanPerformAction",
    "can_be_object_of": "CanBeObjectOf", "is_trajectory_of": "IsTrajectoryOf",
    "uses_feature": "UsesFeature", "sub_task_of": "SubTaskOf", "similar_to": "SimilarTo",
    "corresponds_to": "CorrespondsTo", "spatially_distributed_as.activity":
    "SpatiallyDistributedAs", "spatially_distributed_as": "SpatiallyDistributedAs",
    "can_use": "CanUse", "is_synonym_of": "IsSynonymOf",
    "is_grounded_as_action_sequence": "IsGroundedAsActionSequence",
    "verb_object": "VerbObject", "pobj": "PrepositionalObject", "adjectives": "HasAdjective",
    "adverbial_modifier": "AdverbialModifier",
    "sequence-representation": "SequenceRepresentation",
}
ALIASES = {"same_synset": "IsSynonymOf", "is_hyponym_of": "IsTypeOf",
           "activity_params": "HasParameters", "has_parameter": "HasParameters",
           "has_weights": "HasParameters"}


@pytest.mark.parametrize("legacy, expected", sorted((ORIGINAL_CLIENT_TYPES | ALIASES).items()))
def test_every_legacy_name_maps_to_a_built_in_type(legacy, expected):
    assert legacy_edge_type(legacy) == expected
    assert legacy_edge_type("#" + legacy) == expected  # as the Backend's sample wrote them
    assert expected in BUILTIN_EDGE_TYPES
    assert LEGACY_EDGE_TYPES[legacy] == expected


# -- API and CLI ------------------------------------------------------------------------------
def test_api_types_register_list_and_use(client):
    from fixtures_api import ADMIN, assert_envelope

    listing = client.get("/types").json()
    assert {"name": "CanUse", "description": BUILTIN_EDGE_TYPES["CanUse"],
            "builtin": True} in listing["types"]
    assert listing["legacy"]["has_3dshape"] == "Has3DShape"
    item = {"name": "HasWeightsApi", "description": "src has the learned weights dst"}
    assert_envelope(client.post("/types", json=item), 401)  # anonymous contributes, no admin
    assert_envelope(client.post("/types", json=item, headers={"X-API-Key": "contrib-key"}), 403)
    bad = assert_envelope(client.post("/types", json={**item, "name": "has weights"},
                                      headers=ADMIN), 422)
    assert "CamelCase" in bad["message"]
    assert "is built in" in assert_envelope(client.post(
        "/types", json={**item, "name": "HasPart"}, headers=ADMIN), 422)["message"]
    r = client.post("/types", json=item, headers=ADMIN)
    assert r.status_code == 201, r.text
    assert {**item, "builtin": False} in r.json()["types"]
    assert {**item, "builtin": False} in client.get("/types").json()["types"]
    feed_body = {"source": "api-test", "nodes": [{"handle": "net"}, {"handle": "w1"}],
                 "edges": [{"src": "net", "type": "HasWeightsApi", "dst": "w1"}]}
    r = client.post("/feeds", json=feed_body)
    assert r.status_code in (201, 202), r.text


def test_api_unknown_type_names_the_register_command(client):
    body = {"source": "api-test", "nodes": [{"handle": "net"}, {"handle": "w1"}],
            "edges": [{"src": "net", "type": "HasWeightsNope", "dst": "w1"}]}
    r = client.post("/feeds", json=body)
    assert r.status_code == 422
    assert "robobrain types add HasWeightsNope --description" in r.text


def test_cli_types_add_and_list(tmp_path, monkeypatch):
    import json

    from typer.testing import CliRunner

    from api.cli import app

    monkeypatch.setenv("ROBOBRAIN_STARTER_KNOWLEDGE", "none")
    base = ["--data-dir", str(tmp_path / "d")]
    runner = CliRunner()
    got = runner.invoke(app, [*base, "types", "add", "HasWeightsCli", "--description",
                              "src has the learned weights dst"])
    assert got.exit_code == 0, got.output
    assert "registered: HasWeightsCli" in got.output
    got = runner.invoke(app, [*base, "types", "--json"])
    assert got.exit_code == 0, got.output
    types = {t["name"]: t for t in json.loads(got.stdout)["types"]}
    assert types["HasWeightsCli"] == {"name": "HasWeightsCli", "builtin": False,
                                      "description": "src has the learned weights dst"}
    got = runner.invoke(app, [*base, "types", "add", "has_weights", "-d", "x"])
    assert got.exit_code == 3 and "must be CamelCase" in got.output
    feed = tmp_path / "f.json"
    feed.write_text(json.dumps({"source": "cli", "nodes": [{"handle": "a"}, {"handle": "b"}],
                                "edges": [{"src": "a", "type": "HasWeightsCli", "dst": "b"}]}))
    got = runner.invoke(app, [*base, "ingest", str(feed)])
    assert got.exit_code == 0, got.output
    assert "applied 1 feed(s), rejected 0" in got.output
    got = runner.invoke(app, [*base, "types"])
    assert got.exit_code == 0 and "HasWeightsCli" in got.output and "has_3dshape" in got.output


def test_docs_list_every_legacy_name():
    from pathlib import Path

    doc = (Path(__file__).resolve().parents[1] / "docs" / "legacy.md").read_text()
    missing = [f"| `{k}` | `{v}`" for k, v in LEGACY_EDGE_TYPES.items()
               if f"| `{k}` | `{v}`" not in doc]
    assert not missing, f"docs/legacy.md lacks: {missing}"


def test_rql_knows_a_type_registered_by_another_process(settings):
    """A server's RQL learns a type the CLI (another process) registered in its KB."""
    import rql
    from engine.kb import KB

    reader = Engine(settings)  # e.g. a running server
    with pytest.raises(rql.RQLError, match="unknown edge type 'HasWeightsRql'"):
        rql.execute(reader.store, "fetch (u) -> ['HasWeightsRql'] -> (v)")
    other = KB(settings.data_dir / "kb.sqlite")  # e.g. `robobrain types add` elsewhere
    other.submit("edge_type", registration("HasWeightsRql", "d", user="admin", nonce="r"),
                 source="admin")
    other.close()
    assert rql.execute(reader.store, "fetch (u) -> ['HasWeightsRql'] -> (v)")["result"] == []
    reader.close()


def test_cli_types_add_while_another_process_builds(tmp_path, monkeypatch):
    """With a server (here: another KB holder) building, the registration is queued for it."""
    from typer.testing import CliRunner

    from api.cli import app
    from engine.kb import KB

    monkeypatch.setenv("ROBOBRAIN_STARTER_KNOWLEDGE", "none")
    data = tmp_path / "d"
    base = ["--data-dir", str(data)]
    runner = CliRunner()
    assert runner.invoke(app, [*base, "types"]).exit_code == 0  # creates the data dir
    server = KB(data / "kb.sqlite")
    assert server.acquire_builder().mine
    try:
        got = runner.invoke(app, [*base, "types", "add", "HasWeightsBusy", "-d", "d"])
        assert got.exit_code == 0, got.output
        assert "queued for" in got.output
        assert [d.status for d in server.list_documents(kind="edge_type")] == ["queued"]
        got = runner.invoke(app, [*base, "types"])  # lists what is applied, does not fail
        assert got.exit_code == 0, got.output
    finally:
        server.close()
