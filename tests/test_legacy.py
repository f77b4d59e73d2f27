"""The legacy RoboBrain format as the original accepted it: the Client README's sample, the
Backend's own sample (``#same_synset: #0 -> #1``, with its bookkeeping fields), type names
with digits, dashes and dots, ``#$`` hashtags as media nodes, PlanIt-style ``nodeProps`` /
``edgeProps``, and per-edge provenance in ``explain`` and the node panel."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from fastapi.testclient import TestClient

import rql
from api.app import create_app
from engine.inference.explain import explain
from engine.media import LocalMediaStore
from ingest.errors import FeedError
from ingest.legacy import is_legacy, legacy_to_native
from ingest.media import attach_media
from ingest.parser import parse_text, submit_feeds

# The WordNet feed of the original Backend's queue sample (feed/queue_util.py).
BACKEND_SAMPLE = {
    "username": "arzav", "_id": "546e6a2f5caae434656bbc36", "feedtype": "", "mediashow": [],
    "text": "#Simhat_Torah is a synonym of  #Rejoicing_in_the_Law",
    "hashtags": " simhat_torah rejoicing_in_the_law", "mediatype": [],
    "source_url": "http://wordnet.princeton.edu/", "source_text": "WordNet", "mediamap": [],
    "media": [], "keywords": ["Simhat_Torah", "Rejoicing_in_the_Law", "synonym", "wordnet"],
    "upvotes": 0, "graphStructure": ["#same_synset: #0 -> #1", "#same_synset: #1 -> #0"],
}

# A PlanIt feed: the activity's parameters in nodeProps / edgeProps.
PLANIT = {
    "feedtype": "Planning affordance", "source_text": "PlanIt",
    "source_url": "http://planit.cs.cornell.edu/",
    "text": "While #watching a #tv the human is distributed as #$watching_heatmap_3",
    "keywords": ["planit", "watching"], "media": ["watching_3.png"], "mediatype": ["Image"],
    "mediamap": ["#2"], "mediashow": ["True"],
    "graphStructure": ["activity_params: #0 -> #2", "can_use: #0 -> #1"],
    "nodeProps": {"2": {"paramtype": "gaussian", "mu": [0.1, 0.4], "sigma": 0.3}},
    "edgeProps": {"0": {"paramtype": "pi", "weight": 0.7}},
}


def load(engine, *feeds):
    for f in feeds:
        submit_feeds(engine.kb, parse_text(json.dumps(f)))
    engine.drain()
    rejected = [d.reason for d in engine.kb.list_documents(status="rejected")]
    assert not rejected, rejected


def test_documentation_example_loads(engine, legacy_example):
    [parsed] = parse_text(json.dumps(legacy_example))
    assert parsed.format == "legacy" and parsed.original is not None
    submit_feeds(engine.kb, [parsed])
    engine.drain()
    store = engine.store
    nodes = {n.handle: n for n in store.iter_nodes()}
    assert set(nodes) == {"standing_human", "shoe", "heatmap_12", "media:shoe_.jpg"}
    assert nodes["standing_human"].name == "Standing human"
    # the #$ hashtag is the media node itself, typed by mediatype (as the original did)
    assert nodes["heatmap_12"].type == "Image"
    assert nodes["heatmap_12"].media == ["shoe_12_1.jpg_cr.jpg"]
    assert nodes["media:shoe_.jpg"].type == "Image"
    assert nodes["media:shoe_.jpg"].media == ["shoe_.jpg"]
    edges = {e.key for e in store.iter_edges()}
    assert edges == {
        ("shoe", "SpatiallyDistributedAs", "heatmap_12"),
        ("standing_human", "SpatiallyDistributedAs", "heatmap_12"),
        ("standing_human", "CanUse", "shoe"),
        ("shoe", "HasMedia", "media:shoe_.jpg"),
    }
    doc = engine.kb.get(next(iter(nodes["shoe"].sources)))
    assert doc.source == "Hallucinating Humans"
    assert doc.meta["source_url"] == "http://pr.cs.cornell.edu/hallucinatinghumans/"
    assert doc.meta["feed_type"] == "Object Affordance"
    live = {e.key for e in store.iter_edges()}
    engine.rebuild()
    assert {e.key for e in engine.store.iter_edges()} == live


def test_hashtag_media_is_uploaded_with_its_mime_type(tmp_path, legacy_example):
    media_dir = tmp_path / "files"
    media_dir.mkdir()
    jpeg = b"\xff\xd8\xff\xe0\x00\x10JFIF\x00" + b"\x00" * 32
    for name in legacy_example["media"]:
        (media_dir / name).write_bytes(jpeg + name.encode())
    store = LocalMediaStore(tmp_path / "media", max_bytes=10**6)
    [parsed] = parse_text(json.dumps(legacy_example))
    parsed = attach_media(parsed, store, media_dir=media_dir)
    heat = next(n for n in parsed.feed.nodes if n.ref == "heatmap_12")
    [ref] = heat.media
    assert ref.key and ref.uri == "shoe_12_1.jpg_cr.jpg"
    assert store.stat(ref.key).mime == "image/jpeg"


def test_client_readme_sample_with_local_paths(tmp_path, engine, legacy_example):
    """The Client README's sample names media by local path ('image' in lower case): nodes
    are named by the file name (as the original did), the path is kept, uploads find it."""
    legacy_example["media"] = ["/home/ozan/ilcrf/images/shoe_.jpg",
                               "/home/ozan/ilcrf/shoe_12_1.jpg_cr.jpg"]
    legacy_example["mediatype"] = ["Image", "image"]
    load(engine, legacy_example)
    nodes = {n.handle: n for n in engine.store.iter_nodes()}
    assert set(nodes) == {"standing_human", "shoe", "heatmap_12", "media:shoe_.jpg"}
    assert nodes["heatmap_12"].type == "Image"
    assert nodes["heatmap_12"].media == ["shoe_12_1.jpg_cr.jpg"]
    assert nodes["heatmap_12"].props == {"mediapath": "/home/ozan/ilcrf/shoe_12_1.jpg_cr.jpg"}
    assert nodes["media:shoe_.jpg"].props == {"mediapath": "/home/ozan/ilcrf/images/shoe_.jpg"}
    media_dir = tmp_path / "files"
    media_dir.mkdir()
    for name in ("shoe_.jpg", "shoe_12_1.jpg_cr.jpg"):
        (media_dir / name).write_bytes(b"\xff\xd8\xff\xe0\x00\x10JFIF\x00" + name.encode())
    store = LocalMediaStore(tmp_path / "media", max_bytes=10**6)
    [parsed] = parse_text(json.dumps(legacy_example))
    parsed = attach_media(parsed, store, media_dir=media_dir)
    assert all(ref.key for n in parsed.feed.nodes for ref in n.media)


def test_hashtag_ends_at_space_or_period(legacy_example):
    legacy_example["text"] = "A #cup.is #Mug_handle near #$img_3."
    native, issues = legacy_to_native(legacy_example | {"graphStructure": [], "media": [],
                                                         "mediamap": [], "mediatype": []})
    assert not issues
    assert [(n["ref"], n["type"]) for n in native["nodes"]] == [
        ("cup", "Concept"), ("mug_handle", "Concept"), ("img_3", "Media")]


def test_sentence_punctuation_is_not_part_of_a_hashtag(legacy_example):
    legacy_example["text"] = "A #cup, a #mug; and (#plate) #feature_id_2!"
    legacy_example |= {"graphStructure": ["has_part: #0 -> #3"], "media": [], "mediamap": [],
                       "mediatype": [], "keywords": "Human,Affordance, Object"}
    native, issues = legacy_to_native(legacy_example)
    assert not issues
    assert [n["ref"] for n in native["nodes"]] == ["cup", "mug", "plate", "feature_id_2"]
    assert native["props"]["keywords"] == ["Human", "Affordance", "Object"]  # a joined string


def test_backend_sample_with_hashed_edge_type_and_bookkeeping_fields(engine):
    load(engine, BACKEND_SAMPLE)
    names = {n.handle: n.name for n in engine.store.iter_nodes()}
    edges = {(names[e.src], e.type, names[e.dst]) for e in engine.store.iter_edges()}
    assert edges == {("Simhat Torah", "IsSynonymOf", "Rejoicing in the Law"),
                     ("Rejoicing in the Law", "IsSynonymOf", "Simhat Torah")}
    [doc] = engine.kb.list_documents(kind="feed")
    # nothing the feed said is dropped: the Backend's fields are kept in the feed's props
    assert doc.body["props"]["fields"] == {
        "username": "arzav", "_id": "546e6a2f5caae434656bbc36",
        "hashtags": " simhat_torah rejoicing_in_the_law", "upvotes": 0}
    e = next(iter(engine.store.iter_edges()))
    assert e.props == {"legacy_type": "same_synset"}  # an alias keeps its own name


@pytest.mark.parametrize("entry, expected", [
    ("has_3dshape: #0 -> #1", "Has3DShape"),
    ("#has_3dshape:#0->#1", "Has3DShape"),
    ("sequence-representation: #0 ->#1", "SequenceRepresentation"),
    ("spatially_distributed_as.activity: #0 -> #1", "SpatiallyDistributedAs"),
    ("  can_use :  #0  ->  #1 ", "CanUse"),
])
def test_type_names_with_digits_dashes_and_dots(legacy_example, entry, expected):
    native, issues = legacy_to_native(legacy_example | {"graphStructure": [entry]})
    assert not issues
    [edge] = [e for e in native["edges"] if e["type"] != "HasMedia"]
    assert edge["type"] == expected


@pytest.mark.parametrize("structure, message", [
    (["can_usee: #0 ->#1"], "did you mean 'CanUse'"),
    (["can_usee: #0 ->#1"], "robobrain types add CanUsee --description"),
    (["can_use: #0 ->#7"], "dangling node reference #7"),
    (["can_use #0 #1"], "missing ':' after the edge type"),
    ([": #0 -> #1"], "the edge type before ':' is empty"),
    (["can use: #0 -> #1"], "use letters, digits, '_', '-' or '.'"),
    (["can_use: 0 -> 1"], "after 'can_use:', expected '#i -> #j'"),
    (["can_use: #0 -> "], "after 'can_use:', expected '#i -> #j'"),
    ([7], "expected a string 'edge_type: #i -> #j', got int"),
])
def test_bad_graph_structure_says_which_part_is_wrong(legacy_example, structure, message):
    legacy_example["graphStructure"] = structure
    with pytest.raises(FeedError) as info:
        parse_text(json.dumps(legacy_example))
    [issue] = info.value.issues
    assert issue.path == "graphStructure.0" and message in issue.message


def test_mediamap_length_mismatch(legacy_example):
    legacy_example["mediamap"] = ["#1"]
    with pytest.raises(FeedError) as info:
        parse_text(json.dumps(legacy_example))
    assert any(i.path == "mediamap" for i in info.value.issues)


@pytest.mark.parametrize("field, value, path, message", [
    ("nodeProps", {"9": {"a": 1}}, "nodeProps.9", "no hashtag #9"),
    ("nodeProps", {"x": {"a": 1}}, "nodeProps.x", "no hashtag #x"),
    ("nodeProps", {"0": 3}, "nodeProps.0", "expected an object of props"),
    ("edgeProps", [1], "edgeProps", "expected an object"),
    ("edgeProps", {"5": {}}, "edgeProps.5", "no graphStructure entry #5"),
])
def test_bad_node_and_edge_props(legacy_example, field, value, path, message):
    legacy_example[field] = value
    with pytest.raises(FeedError) as info:
        parse_text(json.dumps(legacy_example))
    [issue] = info.value.issues
    assert issue.path == path and message in issue.message


def test_planit_props_are_kept_and_queryable(engine):
    load(engine, PLANIT)
    heat = engine.store.get_nodes(["watching_heatmap_3"])["watching_heatmap_3"]
    assert heat.props == {"paramtype": "gaussian", "mu": [0.1, 0.4], "sigma": 0.3}
    assert heat.type == "Image" and heat.media == ["watching_3.png"]
    key = ("watching", "HasParameters", "watching_heatmap_3")
    edge = engine.store.get_edges([key])[key]
    assert edge.props == {"paramtype": "pi", "weight": 0.7, "legacy_type": "activity_params"}
    got = rql.execute(engine.store, "fetch ({name: 'watching'}) -> ['HasParameters'] -> "
                                    "(v {paramtype: 'gaussian'})")
    [value] = got["result"]
    assert value["handle"] == "watching_heatmap_3" and value["props"]["sigma"] == 0.3


def test_edge_provenance_in_explain_and_the_node_panel(engine, settings, legacy_example):
    load(engine, legacy_example, PLANIT)
    got = explain(engine.builder, "shoe")
    edge = next(e for e in got["edges"] if e["type"] == "CanUse")
    [doc] = edge["sources"]
    ev = got["evidence"][doc]
    assert ev["source"] == "Hallucinating Humans"
    assert ev["source_url"] == "http://pr.cs.cornell.edu/hallucinatinghumans/"
    assert ev["keywords"] == ["Human", "Affordance", "Object", "shoe", "Standing"]
    with TestClient(create_app(settings, engine)) as client:
        panel = client.get("/nodes/watching").json()
    [e] = [e for e in panel["edges"] if e["type"] == "CanUse"]
    ev = panel["evidence"][e["sources"][0]]
    assert ev["source"] == "PlanIt" and ev["keywords"] == ["planit", "watching"]
    assert ev["source_url"] == "http://planit.cs.cornell.edu/"


def test_cli_explain_prints_edge_evidence(tmp_path: Path, monkeypatch, legacy_example):
    from typer.testing import CliRunner

    from api.cli import app

    monkeypatch.setenv("ROBOBRAIN_STARTER_KNOWLEDGE", "none")
    path = tmp_path / "f.json"
    path.write_text(json.dumps(legacy_example))
    base = ["--data-dir", str(tmp_path / "d")]
    runner = CliRunner()
    assert runner.invoke(app, [*base, "ingest", str(path)]).exit_code == 0
    got = runner.invoke(app, [*base, "explain", "shoe"])
    assert got.exit_code == 0, got.output
    assert "from Hallucinating Humans <http://pr.cs.cornell.edu/hallucinatinghumans/>" in (
        got.output)
    assert "keywords Human, Affordance, Object, shoe, Standing" in got.output


# -- the conversion, field by field (fast: the mutation run of ingest/legacy.py uses these) --
def issues_of(obj: dict) -> list[tuple[str, str]]:
    return [(i.path, i.message) for i in legacy_to_native(obj)[1]]


def test_what_counts_as_legacy():
    assert is_legacy({"text": "#a"}) and is_legacy({"graphStructure": []})
    assert is_legacy({"feedtype": "x", "source": "s"})
    assert not is_legacy({"nodes": [], "text": "a native feed with a stray field"})
    assert not is_legacy({"source": "s", "edges": []}) and not is_legacy({})


def test_each_field_of_the_wrong_type_is_named():
    got = issues_of({"text": 5, "media": "a.jpg", "mediamap": {}, "mediatype": 1,
                     "mediashow": True, "graphStructure": 3, "keywords": 4})
    assert got == [("text", "expected str, got int"),
                   ("graphStructure", "expected list, got int"),
                   ("media", "expected list, got str"), ("mediamap", "expected list, got dict"),
                   ("mediatype", "expected list, got int"), ("mediashow", "expected list, got bool"),
                   ("keywords", "expected list, got int"),
                   ("text", "no #hashtags: a legacy feed names its nodes as #words")]
    assert issues_of({"graphStructure": []}) == [
        ("text", "missing field: the sentence with #hashtags")]
    assert issues_of({"text": "#a", "nodeProps": [1]}) == [
        ("nodeProps", 'expected an object {"0": {...}} by hashtag index, got list')]


def test_comma_joined_lists_of_the_backend():
    native, issues = legacy_to_native({
        "text": "A #cup on a #table", "graphStructure": "can_use: #0 -> #1, ,is_type_of:#1->#0",
        "keywords": "cup, table ,, kitchen"})
    assert issues == []
    assert native["edges"] == [{"src": "cup", "type": "CanUse", "dst": "table"},
                               {"src": "table", "type": "IsTypeOf", "dst": "cup"}]
    assert native["props"] == {"text": "A #cup on a #table",
                               "keywords": ["cup", "table", "kitchen"], "format": "legacy"}
    assert (native["source"], native["source_url"], native["feed_type"]) == (
        "legacy", "", "generic")


def test_a_colon_inside_the_type_and_a_hashed_x_type():
    assert issues_of({"text": "#a #b", "graphStructure": ["has:part: #0 -> #1"]}) == [
        ("graphStructure.0", "after 'has:', expected '#i -> #j' (hashtag indexes, from 0), "
                             "got 'part: #0 -> #1'")]
    [(path, message)] = issues_of({"text": "#a #b", "graphStructure": ["#Xylo_of: #0 -> #1"]})
    assert path == "graphStructure.0" and "'Xylo_of'" in message


@pytest.mark.parametrize("kind, expected", [
    ("point_cloud", "PointCloud"), ("heat-map", "HeatMap"), ("deep feature", "DeepFeature"),
    ("IMAGE", "Image"), ("p3d", "P3d"), ("3d", "Media"), ("", "Media"), ("_", "Media"),
])
def test_media_node_types_from_mediatype(kind, expected):
    native, issues = legacy_to_native({"text": "The #$shot of a #cup", "media": ["s.png"],
                                       "mediatype": [kind], "mediamap": ["#0"]})
    assert issues == [] and native["nodes"][0]["type"] == expected


def test_mediashow_per_file_and_its_default():
    native, issues = legacy_to_native({
        "text": "A #cup", "media": ["a.png", "b.png", "c.png"],
        "mediamap": ["#0", "#0", "#0"], "mediashow": ["False", "FALSE"]})
    assert issues == []
    shows = {n["name"]: n["media"][0]["show"] for n in native["nodes"] if "media" in n}
    assert shows == {"a.png": False, "b.png": False, "c.png": True}  # c: no entry, shown
    native, _ = legacy_to_native({"text": "A #cup", "media": ["a.png"], "mediamap": ["#0"],
                                  "mediashow": ["True"]})
    assert [n["media"][0] for n in native["nodes"] if "media" in n] == [
        {"uri": "a.png", "show": True}]


RICH = {"text": "The #cup and the #$cup: a #cup on a #Table_Top shown as #$heat",
        "feedtype": "Object Affordance", "source_text": "Lab", "source_url": "http://lab.example",
        "username": "arzav", "_id": "x1",
        "media": ["/home/u/cup.jpg", "heat.png", "extra.png", "  "],
        "mediatype": ["Image", "heatmap"], "mediamap": ["#1", "#4", "#0#3", "#9"],
        "mediashow": [],
        "graphStructure": ["has_appearance: #0 -> #1", "same_synset: #2 -> #3",
                           "can_use: #3 -> #0"],
        "nodeProps": {"0": {"a": 1}, "2": {"b": 2}}, "edgeProps": {"2": {"w": 0.5}}}


def test_a_rich_feed_converted_whole():
    """Worked by hand: #0 and #2 are one node (props merged), #$cup beside #cup is '$cup',
    the #$ hashtags are their media files (typed by mediatype, path kept), 'extra.png' tied
    to no #$ hashtag is a media node of its own with a HasMedia edge per hashtag."""
    native, issues = legacy_to_native(RICH)
    assert [(i.path, i.message) for i in issues] == [
        ("mediatype", "has 2 entries but media has 4"), ("media.3", "expected a file name")]
    shown = [{"uri": u, "show": True} for u in ("cup.jpg", "heat.png", "extra.png")]
    assert native == {
        "source": "Lab", "source_url": "http://lab.example", "feed_type": "Object Affordance",
        "nodes": [
            {"ref": "cup", "name": "cup", "type": "Concept", "props": {"a": 1, "b": 2}},
            {"ref": "$cup", "name": "cup", "type": "Image", "media": [shown[0]],
             "props": {"mediapath": "/home/u/cup.jpg"}},
            {"ref": "table_top", "name": "Table Top", "type": "Concept"},
            {"ref": "heat", "name": "heat", "type": "Heatmap", "media": [shown[1]]},
            {"ref": "media:extra.png", "handle": "media:extra.png", "name": "extra.png",
             "type": "Image", "media": [shown[2]]},
        ],
        "edges": [
            {"src": "cup", "type": "HasAppearance", "dst": "$cup"},
            {"src": "cup", "type": "IsSynonymOf", "dst": "table_top",
             "props": {"legacy_type": "same_synset"}},
            {"src": "table_top", "type": "CanUse", "dst": "cup", "props": {"w": 0.5}},
            {"src": "cup", "type": "HasMedia", "dst": "media:extra.png"},
            {"src": "table_top", "type": "HasMedia", "dst": "media:extra.png"},
        ],
        "props": {"text": RICH["text"], "keywords": [], "format": "legacy",
                  "fields": {"username": "arzav", "_id": "x1"}},
    }


def test_a_concept_after_its_media_hashtag_and_dangling_media_ties():
    native, issues = legacy_to_native({"text": "#$cup then #cup", "media": ["c.png", "d.png"],
                                       "mediamap": ["#0", "#1#7"]})
    assert [n["ref"] for n in native["nodes"]] == ["cup", "cup.concept", "media:d.png"]
    assert [(i.path, i.message) for i in issues] == [("mediamap.1", "dangling node reference #7")]
    assert native["edges"] == [{"src": "cup.concept", "type": "HasMedia", "dst": "media:d.png"}]
    _, issues = legacy_to_native({"text": "#a #b", "graphStructure": ["can_use: #0 -> #2"]})
    assert [(i.path, i.message) for i in issues] == [
        ("graphStructure.0", "dangling node reference #2: the text has 2 hashtag(s), #0..#1")]


def test_props_by_index_bounds_each_bad_key_and_the_wrong_types_defaults():
    """Index == the number of hashtags is one past the last: refused (an off-by-one here
    would attach props to no node). Every bad key is reported, the good ones still apply."""
    native, issues = legacy_to_native({"text": "#a #b", "nodeProps": {
        "2": {"x": 1}, "z": {}, "0": 3, "1": {"ok": True}}})
    assert [(i.path, i.message) for i in issues] == [
        ("nodeProps.2", "no hashtag #2: the feed has 2 (hashtag indexes 0..1)"),
        ("nodeProps.z", "no hashtag #z: the feed has 2 (hashtag indexes 0..1)"),
        ("nodeProps.0", "expected an object of props, got int")]
    assert [n.get("props") for n in native["nodes"]] == [None, {"ok": True}]
    native, _ = legacy_to_native({"text": 5, "keywords": 4})
    assert (native["props"]["text"], native["props"]["keywords"]) == ("", [])


def test_a_media_tie_past_the_media_list_is_not_a_file():
    native, issues = legacy_to_native({"text": "A #$pic", "media": [], "mediamap": ["#0"]})
    assert native["nodes"] == [{"ref": "pic", "name": "pic", "type": "Media"}]
    assert [(i.path, i.message) for i in issues] == [
        ("mediamap", "has 1 entries but media has 0")]


def test_boundaries_every_bad_entry_and_media_types_by_default():
    """A mediamap index equal to the number of hashtags is one past the last (dangling, not a
    crash); every bad graphStructure entry and media file is reported, not only the first."""
    native, issues = legacy_to_native({
        "text": "A #$pic of a #cup", "media": ["p.png", "q.ply", "r.bin", 7, "  "],
        "mediatype": ["", "point_cloud", "3d", "x", "y"], "mediamap": ["#0", "#1#2", "#1", "", ""],
        "graphStructure": ["can_use #0 #1", "can_use: #0 -> #9", "no_such_type: #0 -> #1",
                           "can_use: #1 -> #0"]})
    expected = [("graphStructure.0", "missing ':' after the edge type"),
                ("graphStructure.1", "dangling node reference #9"),
                ("graphStructure.2", "unknown edge type 'no_such_type'"),
                ("mediamap.1", "dangling node reference #2"),
                ("media.3", "expected a file name"), ("media.4", "expected a file name")]
    assert len(issues) == len(expected)
    assert all(i.path == path and i.message.startswith(start)
               for i, (path, start) in zip(issues, expected, strict=True)), issues
    assert native["edges"][0] == {"src": "cup", "type": "CanUse", "dst": "pic"}  # after them
    types = {n["ref"]: n["type"] for n in native["nodes"]}
    assert types == {"pic": "Media", "cup": "Concept", "media:q.ply": "PointCloud",
                     "media:r.bin": "Media"}
    native, _ = legacy_to_native({"text": "A #$pic", "media": ["p.png"], "mediamap": ["#0"]})
    assert native["nodes"][0]["type"] == "Image"  # no mediatype entry: an image
