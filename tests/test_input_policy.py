"""The input policy (engine/input_policy.py): hostile input answers 400 / 422 in the error
envelope, never 500, and changes nothing: lone surrogates, deep nesting, NaN / Infinity,
control characters, trailing newlines, huge integers; in feeds, edits, feedback, RQL programs
and params, /rql/explain and saved definitions. After a 500 the connection stays open."""

from __future__ import annotations

import json
import socket
import threading
import time
from collections.abc import Iterator
from pathlib import Path

import pytest
import uvicorn
from fastapi.testclient import TestClient
from fixtures_api import seed
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from api.app import create_app
from engine import input_policy as policy
from engine.kb import KB, canonical_json
from engine.runtime import Engine
from engine.settings import Settings
from ingest.errors import FeedError
from ingest.parser import parse_text


def nest(depth: int, leaf: str = '"x"') -> str:
    """JSON text of objects nested ``depth`` deep (built as text: no recursion)."""
    return '{"a":' * depth + leaf + "}" * depth


def nested_list(depth: int) -> str:
    return "[" * depth + "1" + "]" * depth


# -- the policy itself ----------------------------------------------------------------------
def test_json_issues_name_each_problem_and_its_path() -> None:
    value = json.loads('{"a": ["ok", "\\ud800"], "\\udc00": 1, "n": NaN, "i": -Infinity, '
                       '"big": ' + "9" * 30 + ', "fine": [1, 2.5, true, null]}')
    issues = {i.path: i.message for i in policy.json_issues(value)}
    assert set(issues) == {"a.1", "", "n", "i", "big"}
    assert "lone surrogate U+D800" in issues["a.1"]
    assert "U+DC00" in issues[""] and "key" in issues[""]
    assert "NaN" in issues["n"] or "nan" in issues["n"]
    assert "64 bits" in issues["big"]
    assert policy.json_issues({"fine": [1, 2.5, True, None, "é 😀"]}) == []


def test_depth_is_bounded_by_the_setting_and_walked_without_recursion() -> None:
    deep = json.loads(nest(900))  # deeper than the interpreter's stack would allow
    [issue] = policy.json_issues(deep)
    assert "nested deeper than 64 levels" in issue.message and "input_max_depth" in issue.message
    assert policy.json_issues(json.loads(nest(63))) == []
    Engine(Settings(data_dir=Path("/tmp/unused-policy"), starter_knowledge="none",
                    input_max_depth=10)).close()
    try:
        assert policy.json_issues(json.loads(nest(12)))
        assert policy.max_depth() == 10
    finally:
        policy.configure(max_depth=policy.DEFAULT_MAX_DEPTH)


def test_names_and_types_are_one_line_of_printable_text() -> None:
    for bad in ("a\x00b", "a\x1bb", "a\u202eb", "a\u2028b", "a\x85b", "\ud800"):
        assert policy.name_problem(bad) is not None, repr(bad)
    assert policy.name_problem("mug.n.04") is None and policy.name_problem("tasse_à_café") is None
    assert policy.node_type_problem("Concept\n") is not None  # fullmatch: no trailing newline
    assert policy.node_type_problem("concept") is not None
    assert policy.node_type_problem("PointCloud") is None


def test_anchored_checks_refuse_a_trailing_newline() -> None:
    """``^...$`` lets 'x\\n' through in Python (``$`` matches before a final newline): the
    project's anchored checks end with ``\\Z``."""
    from engine.media import InvalidMediaKey, check_key
    from engine.model import check_type_name, register_node_type

    with pytest.raises(ValueError, match="CamelCase"):
        check_type_name("HasPart\n")
    with pytest.raises(ValueError, match="CamelCase"):
        register_node_type("Concept\n")
    with pytest.raises(InvalidMediaKey):
        check_key("0" * 64 + "\n")
    assert check_key("0" * 64) == "0" * 64


def test_loads_refuses_what_json_loads_would_store_or_crash_on() -> None:
    for text, expect in (("[NaN]", "NaN"), ('{"x": Infinity}', "Infinity"),
                         (nest(5000), "nested deeper"), ("9" * 5000, "digits")):
        with pytest.raises(policy.InputRejected, match=expect):
            policy.loads(text)
    with pytest.raises(json.JSONDecodeError):
        policy.loads("{")


def test_the_kb_names_the_field_it_cannot_store(tmp_path: Path) -> None:
    with pytest.raises(policy.InputRejected, match="nodes.0.name"):
        canonical_json({"nodes": [{"name": "\ud800"}]})
    kb = KB(tmp_path / "kb.sqlite")
    with pytest.raises(policy.InputRejected):
        kb.submit("feed", {"x": json.loads(nest(300))}, source="s")
    assert kb.counts() == {}
    kb.close()


# -- the feed parser ------------------------------------------------------------------------
@pytest.mark.parametrize("text, path, expect", [
    ('{"source": "s", "nodes": [{"handle": "a", "name": "\\ud800"}]}', "nodes.0.name",
     "lone surrogate"),
    ('{"source": "s", "nodes": [{"handle": "a", "props": {"x": NaN}}]}', "", "NaN"),
    ('{"source": "s", "nodes": [{"handle": "a\\u0000"}]}', "nodes.0.handle", "U+0000"),
    ('{"source": "s", "nodes": [{"handle": "a", "type": "Concept\\n"}]}', "nodes.0.type",
     "U+000A"),
    ('{"source": "s", "nodes": [{"handle": "a", "type": "concept"}]}', "nodes.0.type",
     "CamelCase"),
    ('{"source": "s\\u202e", "nodes": [{"handle": "a"}]}', "source", "U+202E"),
    ('{"source": "s", "nodes": [{"handle": "a", "media": [{"key": "\\u0000"}]}]}',
     "nodes.0.media.0.key", "U+0000"),
    ('{"source": "s", "nodes": [{"handle": "a", "props": ' + nest(300) + "}]}",
     "nodes.0.props.a.a", "nested deeper"),
    ('{"source": "s", "nodes": [{"handle": "a", "props": ' + nest(3000) + "}]}", "",
     "nested deeper"),
    ('{"source": "s", "nodes": [{"handle": "a", "props": {"n": ' + "1" * 5000 + "}}]}", "",
     "digits"),
    ('{"source": "s", "nodes": [{"handle": "a"}]}\n{"source": "s", "nodes": [{"name": '
     '"\\udfff"}]}', "nodes.0.name", "lone surrogate"),
])
def test_the_feed_parser_refuses_hostile_feeds(text: str, path: str, expect: str) -> None:
    with pytest.raises(FeedError) as err:
        parse_text(text)
    [issue] = err.value.issues
    assert issue.path.startswith(path) and expect in issue.message, issue
    assert bool(issue.path) == bool(path)


def test_edge_refs_are_normalized_as_handles() -> None:
    [parsed] = parse_text('{"source": "s", "nodes": [{"handle": " mug  n 04 "}, {"handle": '
                          '"cup"}], "edges": [{"src": "mug n 04", "type": "CanUse", '
                          '"dst": " cup"}]}')
    edge = parsed.feed.edges[0]
    assert (parsed.feed.nodes[0].handle, edge.src, edge.dst) == ("mug_n_04", "mug_n_04", "cup")


# -- the API --------------------------------------------------------------------------------
@pytest.fixture(scope="module")
def api(tmp_path_factory: pytest.TempPathFactory) -> Iterator[tuple[TestClient, Engine]]:
    s = Settings(data_dir=tmp_path_factory.mktemp("policy"), starter_knowledge="none",
                 apply_wait_s=2.0, api_keys={"admin-key": "admin"}, anonymous_role="contribute")
    eng = Engine(s)
    seed(eng)
    with TestClient(create_app(s, eng), raise_server_exceptions=False) as client:
        yield client, eng
    eng.close()


HOSTILE = {
    "feed surrogate": ("/feeds", '{"source": "s", "nodes": [{"handle": "a", "name": "\\ud800"}]}'),
    "feed surrogate key": ("/feeds", '{"source": "s", "nodes": [{"handle": "a", "props": '
                           '{"\\udc00": 1}}]}'),
    "feed NaN": ("/feeds", '{"source": "s", "nodes": [{"handle": "a", "props": {"x": NaN}}]}'),
    "feed control": ("/feeds", '{"source": "s", "nodes": [{"handle": "a\\u0007"}]}'),
    "feed type newline": ("/feeds", '{"source": "s", "nodes": [{"handle": "a", "type": '
                          '"Concept\\n"}]}'),
    "feed big int": ("/feeds", '{"source": "s", "nodes": [{"handle": "a", "props": {"n": '
                     + "7" * 5000 + "}}]}"),
    "feedback surrogate": ("/feedback", '{"target": {"handle": "\\ud800"}, "verdict": '
                           '"approve"}'),
    "feedback edge surrogate": ("/feedback", '{"target": {"src": "human", "type": "CanUse", '
                                '"dst": "\\ud800"}, "verdict": "approve"}'),
    "feedback user": ("/feedback", '{"target": {"handle": "human"}, "verdict": "approve", '
                      '"user": "\\udbff"}'),
    "edit surrogate": ("/edits", '{"op": "add_node", "node": {"handle": "z", "name": "\\ud800"}}'),
    "edit edge type": ("/edits", '{"op": "add_edge", "edge": {"src": "human", "type": '
                       '"\\ud800", "dst": "cup"}}'),
    "edit NaN": ("/edits", '{"op": "add_node", "node": {"handle": "z", "props": {"x": '
                 'Infinity}}}'),
    "rql literal": ("/rql", '{"program": "\'\\ud800\'"}'),
    "rql param": ("/rql", '{"program": "$x", "params": {"x": "\\ud800"}}'),
    "rql param NaN": ("/rql", '{"program": "$x", "params": {"x": NaN}}'),
    "rql big int": ("/rql", '{"program": "' + "9" * 6000 + '"}'),
    "explain literal": ("/rql/explain", '{"program": "\'\\ud800\'"}'),
    "explain param": ("/rql/explain", '{"program": "$x", "params": {"x": "\\ud800"}}'),
    "trust": ("/admin/trust/x", '{"trust": NaN}'),
}
for _d in (251, 254, 300, 500, 2000):
    HOSTILE[f"feed props {_d}"] = ("/feeds", '{"source": "s", "nodes": [{"handle": "a", '
                                   f'"props": {nest(_d)}}}]}}')
    HOSTILE[f"edit props {_d}"] = ("/edits", '{"op": "add_node", "node": {"handle": "z", '
                                   f'"props": {nest(_d)}}}}}')
    HOSTILE[f"rql params {_d}"] = ("/rql", f'{{"program": "$x", "params": {{"x": {nest(_d)}}}}}')
for _d in (254, 260, 300, 400, 500):
    HOSTILE[f"rql answer {_d}"] = ("/rql", f'{{"program": "{nested_list(_d)}"}}')


@pytest.mark.parametrize("name", sorted(HOSTILE))
def test_hostile_input_answers_4xx_in_the_envelope(api, name: str) -> None:
    client, eng = api
    path, body = HOSTILE[name]
    before = eng.kb.counts()
    admin = path.startswith("/admin")
    r = (client.put if admin else client.post)(
        path, content=body.encode(), headers={"content-type": "application/json",
                                              **({"x-api-key": "admin-key"} if admin else {})})
    assert r.status_code in (400, 422), (r.status_code, r.text[:300])
    error = r.json()["error"]
    assert set(error) == {"type", "message", "details"} and error["message"]
    assert eng.kb.counts() == before, "refused input changes nothing"


def test_a_body_too_deep_for_the_json_parser_says_why(api) -> None:
    client, _ = api
    r = client.post("/edits", content=('{"op": "add_node", "node": {"handle": "z", "props": '
                                       + nest(5000) + "}}").encode(),
                    headers={"content-type": "application/json"})
    assert r.status_code == 400 and "input_max_depth" in r.json()["error"]["message"]


def test_trust_refuses_a_source_with_control_characters(api) -> None:
    client, eng = api
    r = client.put("/admin/trust/bad%00source", json={"trust": 0.5},
                   headers={"x-api-key": "admin-key"})
    assert r.status_code == 422 and "U+0000" in r.json()["error"]["message"]
    assert "bad\x00source" not in eng.kb.trust()


def test_definitions_refuse_hostile_sources(api) -> None:
    client, _ = api
    for body in ('{"source": "x := \'\\ud800\'"}', '{"source": "x := ' + "1" * 5000 + '"}'):
        r = client.put("/definitions/x", content=body.encode(),
                       headers={"content-type": "application/json"})
        assert r.status_code in (400, 422), r.text[:300]


# Strings an attacker tries: lone surrogates, controls, bidi overrides, trailing newlines.
HOSTILE_CHARS = st.sampled_from(["\ud800", "\udfff", "\x00", "\x1b", "\x7f", "\x85", "\u202e",
                                 "\u2028", "\u2066", "\n", "\r\n", "\t", "'", '"', "\\", "$",
                                 "\ufeff", "😀", "é"])
HOSTILE_TEXT = st.lists(st.one_of(HOSTILE_CHARS, st.text(max_size=3)), max_size=6).map("".join)


def _bodies(text: str, n: float) -> list[tuple[str, dict]]:
    return [
        ("/feeds", {"source": text or "s", "nodes": [{"handle": text or "h", "name": text or "n",
                                                       "type": text or "Concept",
                                                       "props": {text: n}}],
                    "edges": [{"src": text or "h", "type": text or "CanUse", "dst": text or "h"}]}),
        ("/feedback", {"target": {"handle": text}, "verdict": "approve", "user": text}),
        ("/feedback", {"target": {"src": text, "type": "CanUse", "dst": "cup"},
                       "verdict": text}),
        ("/edits", {"op": "add_edge", "edge": {"src": "human", "type": text, "dst": text,
                                               "props": {"k": text}}}),
        ("/edits", {"op": "add_node", "node": {"handle": text, "type": text}}),
        ("/rql", {"program": f"fetch ({{handle: '{text}'}}) -> (v)", "params": {"p": text}}),
        ("/rql", {"program": text or "1", "params": {text: n}}),
        ("/rql/explain", {"program": text or "1", "params": {"p": [text, n]}}),
    ]


@given(text=HOSTILE_TEXT, n=st.one_of(st.floats(allow_nan=True, allow_infinity=True),
                                      st.integers(min_value=-(2**70), max_value=2**70)))
@settings(max_examples=60, deadline=None, suppress_health_check=list(HealthCheck))
def test_hostile_strings_never_get_a_5xx(api, text: str, n: float) -> None:
    client, _ = api
    for path, body in _bodies(text, n):
        raw = json.dumps(body, ensure_ascii=True)  # lone surrogates as \\uXXXX escapes
        r = client.post(path, content=raw.encode(), headers={"content-type":
                                                              "application/json"})
        assert r.status_code < 500, (path, raw[:200], r.text[:300])
        if r.status_code >= 400:
            assert set(r.json()["error"]) == {"type", "message", "details"}


# -- a real server: a 500 keeps the keep-alive connection ------------------------------------
def _request(sock: socket.socket, method: str, path: str, body: bytes = b"") -> str:
    head = (f"{method} {path} HTTP/1.1\r\nHost: t\r\nContent-Type: application/json\r\n"
            f"Content-Length: {len(body)}\r\n\r\n").encode()
    sock.sendall(head + body)
    data = b""
    while b"\r\n\r\n" not in data:
        chunk = sock.recv(65536)
        if not chunk:
            return "closed"
        data += chunk
    header, rest = data.split(b"\r\n\r\n", 1)
    length = next(int(line.split(b":")[1]) for line in header.split(b"\r\n")
                  if line.lower().startswith(b"content-length"))
    while len(rest) < length:
        rest += sock.recv(65536)
    return header.split(b" ")[1].decode()


def test_the_connection_survives_a_500_and_hostile_input(tmp_path: Path) -> None:
    s = Settings(data_dir=tmp_path, starter_knowledge="none")
    eng = Engine(s)
    seed(eng)
    app = create_app(s, eng)

    @app.get("/test-only-fails")
    def fails() -> None:  # an unexpected error, as a bug would raise it
        raise RuntimeError("a bug")

    probe = socket.socket()
    probe.bind(("127.0.0.1", 0))
    port = probe.getsockname()[1]
    probe.close()
    server = uvicorn.Server(uvicorn.Config(app, host="127.0.0.1", port=port,
                                           log_level="critical"))
    thread = threading.Thread(target=server.run, daemon=True)
    thread.start()
    deadline = time.time() + 30
    while not server.started and time.time() < deadline:
        time.sleep(0.02)
    try:
        with socket.create_connection(("127.0.0.1", port), timeout=30) as sock:
            assert _request(sock, "GET", "/test-only-fails") == "500"
            assert _request(sock, "GET", "/healthz") == "200", "kept alive after a 500"
            for name in ("feed surrogate", "rql param", "rql answer 300", "edit props 300"):
                path, body = HOSTILE[name]
                assert _request(sock, "POST", path, body.encode()) in ("400", "422"), name
            assert _request(sock, "GET", "/healthz") == "200"
    finally:
        server.should_exit = True
        thread.join(timeout=30)
        eng.close()
