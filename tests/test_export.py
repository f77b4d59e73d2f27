"""Offline subgraphs (engine/export.py, api/offline.py): the exported file answers every
conformance program (the paper's included) and a WordNet slice exactly as the full graph
did; an update equals a fresh export, byte for byte; damaged or foreign files are refused."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path
from typing import Any

import pytest
from rql_conformance import build_graph, load_cases

import rql
from api.offline import OfflineClient, export_programs
from engine import export as ex
from engine.asof import PastGraphs
from engine.memory import MemoryStore
from engine.runtime import Engine
from ingest.parser import submit_feeds
from ingest.wordnet import wordnet_feeds

CASES = [c for c in load_cases() if c.error is None]


def _answer(raw: dict[str, Any]) -> tuple[Any, bool, Any]:
    return raw["result"], raw["truncated"], raw["reason"]


# Every case on the memory store and through the protocol alone; the paper's on Bolt too.
RUNS = [(c, b) for c in CASES for b in ("memory", "memory-protocol", "bolt")
        if b != "bolt" or c.file in ("paper", "sweet_tea")]


@pytest.mark.parametrize(("case", "rql_store"), RUNS, indirect=["rql_store"],
                         ids=[f"{c.id}[{b}]" for c, b in RUNS])
def test_the_exported_file_answers_every_conformance_program_as_the_graph_did(case, rql_store
                                                                            ) -> None:
    """On the RQL backends (memory, protocol-only, Bolt): the file, a memory graph, answers
    as that backend did."""
    store = rql_store
    build_graph(store, case.graph)
    limits = rql.limits_from(case.limits or None)
    online = rql.execute(store, case.program, params=case.params, limits=limits)
    sub = export_programs(store, [case.program], params=case.params, position=7, time=None,
                          limits=limits)
    offline = ex.to_store(ex.read(ex.write(sub)))
    assert offline.count_nodes() <= store.count_nodes()
    again = rql.execute(offline, case.program, params=case.params, limits=limits)
    assert _answer(again) == _answer(online)


def test_the_paper_programs_read_only_their_part_of_the_graph() -> None:
    [case] = [c for c in CASES if c.name == "6.6.2 ascii"]
    store = MemoryStore()
    build_graph(store, case.graph)
    sub = export_programs(store, [case.program], position=1, time=None)
    handles = {n["handle"] for n in sub.nodes}
    assert {"cup", "mug", "shoe", "drinking", "grasping", "wearing"} <= handles
    assert len(handles) < store.count_nodes()
    assert all(e["type"] in ("CanUse", "HasAffordance") for e in sub.edges)


SEEDS = ["mug.n.04", "cup.n.01", "plant.n.02"]
WORDNET_PROGRAMS = [
    "fetch ({handle: 'mug.n.04'}) -['IsTypeOf'*1..3]-> (v)",
    "fetch ({name: 'mug'}) -> ['IsTypeOf'] -> (v)",
    "parts n := fetch ({handle: n}) -> ['HasPart'] -> (v)\nmap(\\v -> v.name) (parts 'mug.n.04')",
    "count (fetch ({handle: 'cup.n.01'}) <- ['IsTypeOf'] - (v))",
    "sort_by belief (fetch ({handle: 'plant.n.02'}) -[*1..2]- (v))",
]


@pytest.fixture(scope="module")
def wordnet_engine(tmp_path_factory: pytest.TempPathFactory) -> Any:
    from engine.settings import Settings

    eng = Engine(Settings(data_dir=tmp_path_factory.mktemp("wn"), starter_knowledge="none"))
    feeds = list(wordnet_feeds(seeds=SEEDS, limit=200, chunk_size=50))
    submit_feeds(eng.kb, feeds[:2])
    eng.drain()
    submit_feeds(eng.kb, feeds[2:])
    eng.drain()
    yield eng
    eng.close()


def test_a_wordnet_slice_answers_offline_as_the_server_did(wordnet_engine: Engine,
                                                            tmp_path: Path) -> None:
    store = wordnet_engine.store
    online = [rql.execute(store, p) for p in WORDNET_PROGRAMS]
    assert all(a["result"] for a in online)
    sub = export_programs(store, WORDNET_PROGRAMS, position=4, time=None)
    path = ex.save(ex.write(sub), tmp_path / "robot.rbk")
    rb = OfflineClient(path)
    assert rb.position == 4 and rb.store.count_nodes() < store.count_nodes() / 2
    for program, want in zip(WORDNET_PROGRAMS, online, strict=True):
        got = rb.query(program)
        assert (got.value, got.truncated, got.reason) == _answer(want), program
        assert got.raw["as_of"]["position"] == 4
    assert len(rb.query(WORDNET_PROGRAMS[0], limit=1).value) == 1


def test_an_update_applied_equals_a_fresh_export_byte_for_byte(wordnet_engine: Engine,
                                                               tmp_path: Path) -> None:
    kb = wordnet_engine.kb
    past = PastGraphs(kb, tmp_path / "asof", every=2)
    old = export_programs(past.graph(2), WORDNET_PROGRAMS, position=2, time=None)
    new = export_programs(wordnet_engine.store, WORDNET_PROGRAMS, position=4, time=None)
    delta = ex.diff(old, new)
    assert 0 < delta.changes < len(new.nodes) + len(new.edges)  # only what changed
    got = ex.apply_delta(ex.read(ex.write(old)), ex.read_delta(delta.to_bytes()))
    assert ex.write(got) == ex.write(new)
    assert len(delta.to_bytes()) < len(ex.write(new))
    with pytest.raises(ex.ExportError, match="this update is for the export at KB position 2"):
        ex.apply_delta(new, delta)  # not its base


def _media_graph(tmp_path: Path) -> tuple[MemoryStore, Any, str]:
    from engine.media import LocalMediaStore
    from engine.model import Edge, Node

    media = LocalMediaStore(tmp_path / "media", max_bytes=1 << 20)
    key = media.put(b"\x89PNG\r\n\x1a\n" + b"x" * 100, filename="h.png").key
    store = MemoryStore()
    store.put_nodes([Node("watching", "watching"), Node("hm", "heatmap", "Heatmap",
                                                          media=[key, "http://x/y.png"])])
    store.put_edges([Edge("watching", "SpatiallyDistributedAs", "hm", 0.7)])
    return store, media, key


def test_media_travel_with_the_file_or_only_their_keys(tmp_path: Path) -> None:
    store, media, key = _media_graph(tmp_path)
    program = "fetch ({name: 'watching'}) -> ['SpatiallyDistributedAs'] -> (v)"
    full = ex.read(ex.write(export_programs(store, [program], position=1, time=None,
                                            media=media)))
    assert full.media[key]["included"] and full.media[key]["mime"] == "image/png"
    rb = OfflineClient(ex.save(ex.write(full), tmp_path / "r.rbk"))
    assert rb.media(key).startswith(b"\x89PNG")
    [node] = rb.query(program).nodes  # links as on a server, answered from the file
    link, uri = node.media_links
    assert (link.key, link.mime, link.size, link.error) == (key, "image/png", 108, None)
    assert rb.download(link) == rb.media(key) and "not a media key" in uri.error
    assert rb.query(program, media_links=False).nodes[0].media_links == []
    keys = ex.read(ex.write(export_programs(store, [program], position=1, time=None,
                                            media=media, include_media=False)))
    assert keys.media[key] == {"mime": None, "size": None, "included": False} and not keys.blobs
    only_keys = OfflineClient(ex.save(ex.write(keys), tmp_path / "k.rbk"))
    with pytest.raises(KeyError, match="holds no media object"):
        only_keys.media(key)
    link = only_keys.query(program).nodes[0].media_links[0]
    assert link.key == key and "exported with --no-media" in link.error
    with pytest.raises(KeyError, match="cannot be read offline.*--no-media"):
        only_keys.download(link)


def _rezip(data: bytes, change: Any) -> bytes:
    with zipfile.ZipFile(io.BytesIO(data)) as z:
        members = {n: z.read(n) for n in z.namelist()}
    change(members)
    buf = io.BytesIO()
    with zipfile.ZipFile(buf, "w") as z:
        for n, v in members.items():
            z.writestr(n, v)
    return buf.getvalue()


def test_damaged_and_foreign_files_are_refused_with_what_to_do(tmp_path: Path) -> None:
    store, media, key = _media_graph(tmp_path)
    good = ex.write(export_programs(store, ["fetch (v)"], position=1, time=None, media=media))
    assert ex.read(good).position == 1

    def graph(m: dict) -> None:
        m["graph.json"] = m["graph.json"].replace(b"0.7", b"0.9")

    def manifest(m: dict) -> None:
        m["manifest.json"] = m["manifest.json"].replace(b'"position":1', b'"position":2')

    def blob(m: dict) -> None:
        m[f"media/{key}"] = b"other"

    def version(m: dict) -> None:
        import orjson

        man = orjson.loads(m["manifest.json"])
        man["version"] = 99
        body = {k: v for k, v in man.items() if k != "checksum"}
        man["checksum"] = ex._sha(ex._json(body))
        m["manifest.json"] = orjson.dumps(man)

    for change, message in [(graph, "graph.json checksum mismatch"),
                            (manifest, "manifest checksum mismatch"),
                            (blob, f"media object {key} is damaged"),
                            (version, "format version 99; this RoboBrain reads version 1")]:
        with pytest.raises(ex.ExportError, match=message):
            ex.read(_rezip(good, change), "robot.rbk")
    with pytest.raises(ex.ExportError, match="not a readable zip archive"):
        ex.read(b"not a zip", "robot.rbk")
    delta = ex.diff(ex.read(good), ex.read(good)).to_bytes()
    with pytest.raises(ex.ExportError, match="is an update"):
        ex.read(delta, "u.rbk")
    with pytest.raises(ex.ExportError, match="nothing to export"):
        export_programs(store, [], position=1, time=None)


def test_an_export_only_reads() -> None:
    rec = ex.RecordingStore(MemoryStore())
    with pytest.raises(ex.ExportError, match="reads the graph only"):
        rec.put_nodes([])
