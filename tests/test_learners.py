"""The learner platform: protocol checks, registry, deterministic npz, publishing through the
KB (bad models change nothing, operator trust wins), and the ``learners`` / ``learn`` CLI."""

from __future__ import annotations

import hashlib
import json
from pathlib import Path

import numpy as np
import pytest
from typer.testing import CliRunner

import rql
from api.cli import EXIT_INVALID, EXIT_NOT_FOUND, app
from engine.media import open_media
from engine.runtime import Engine
from learners import KBSink, ProducerError, default_registry, load_npz, publish
from learners.coactive.producer import TPPProducer
from learners.producer import Model, ParameterSet, check_producer
from learners.publish import build_publication, npz_bytes
from learners.registry import Registry, UnknownProducer


def _model(arrays: dict, *, edge: str = "HasTrajectory", metrics: dict | None = None) -> Model:
    return Model("tpp", (ParameterSet("fragile", edge, arrays, concept_type="Attribute"),),
                 {"algorithm": "tpp"}, {"world": "test"}, 1_797_300_000.0, metrics or {})


def test_npz_bytes_depend_only_on_the_arrays() -> None:
    a = {"w_E": np.arange(75, dtype=np.float64), "w_O": np.ones((6, 6, 4))}
    first = npz_bytes(a)
    assert npz_bytes(dict(reversed(list(a.items())))) == first  # order-independent
    assert npz_bytes({**a, "w_E": a["w_E"] + 1e-12}) != first
    back = load_npz(first)
    assert all(np.array_equal(back[k], v) and back[k].dtype == v.dtype for k, v in a.items())
    with np.load(__import__("io").BytesIO(first)) as z:  # plain numpy reads it too
        assert sorted(z.files) == ["w_E", "w_O"]


def test_handle_is_the_content_hash_of_the_arrays() -> None:
    arrays = {"w": np.eye(3)}
    pub = build_publication(TPPProducer(), _model(arrays))
    key = hashlib.sha256(npz_bytes(arrays)).hexdigest()
    assert pub.handles == (f"tpp.fragile@{key[:12]}",)
    assert set(pub.media) == {key}
    node = next(n for n in pub.feed["nodes"] if n["handle"] == pub.handles[0])
    assert node["props"]["media_key"] == key and node["media"][0]["key"] == key
    assert pub.feed["edges"] == [{"src": "fragile", "type": "HasTrajectory",
                                  "dst": pub.handles[0]}]


@pytest.mark.parametrize("model, message", [
    (_model({"w": np.array([1.0, np.nan])}), "NaN or infinite"),
    (_model({"w": np.ones(2)}, edge="HasTrajectorie"), "did you mean 'HasTrajectory'"),
    (_model({"bad name": np.ones(2)}), "not an identifier"),
    (_model({}), "no arrays"),
    (_model({"w": np.ones(2)}, metrics={"ndcg@1": float("inf")}), "not a finite number"),
])
def test_a_bad_model_is_refused_before_anything_is_written(engine: Engine, model: Model,
                                                           message: str) -> None:
    with pytest.raises(ProducerError, match=message):
        publish(build_publication(TPPProducer(), model), KBSink(engine, open_media(
            engine.settings)))
    assert engine.kb.counts() == {} and engine.kb.trust() == {}
    assert not (Path(engine.settings.data_dir) / "media").exists()


def test_check_producer_names_what_is_wrong() -> None:
    class NoTrain:
        name, version, trust_prior, description = "x", "1", 0.5, ""

    with pytest.raises(ProducerError, match="missing config, train, evaluate, publish"):
        check_producer(NoTrain())
    bad = TPPProducer()
    bad.trust_prior = 1.5
    with pytest.raises(ProducerError, match=r"trust_prior must be in \[0, 1\]"):
        check_producer(bad)
    bad = TPPProducer()
    bad.name = "TPP!"
    with pytest.raises(ProducerError, match="lowercase"):
        check_producer(bad)


def test_registry_suggests_the_closest_name_and_refuses_duplicates() -> None:
    with pytest.raises(UnknownProducer, match="did you mean 'tpp'"):
        default_registry().get("tp")
    reg = Registry()
    reg.register("tpp", TPPProducer)
    with pytest.raises(ProducerError, match="already registered"):
        reg.register("tpp", TPPProducer)


def test_an_operator_trust_is_not_overridden_by_the_prior(engine: Engine) -> None:
    engine.kb.submit("trust", {"source": "learner:tpp", "trust": 0.2, "user": "admin",
                               "nonce": "1"}, source="admin")
    engine.drain()
    publish(build_publication(TPPProducer(), _model({"w": np.ones(3)})),
            KBSink(engine, open_media(engine.settings)))
    assert engine.kb.trust()["learner:tpp"] == 0.2
    [node] = rql.execute(engine.store, "fetch (v:Parameters)")["result"]
    assert node["belief"] == pytest.approx(0.2)


def test_bad_config_is_a_clear_error() -> None:
    producer = TPPProducer()
    config = {**producer.config(quick=True), "feedback": "telepathy"}
    with pytest.raises(ProducerError, match="config.feedback must be one of"):
        producer.train(config)


def invoke(data: Path, *args: str):
    return CliRunner().invoke(app, ["--data-dir", str(data), *args], catch_exceptions=False)


def test_cli_lists_learns_and_publishes(tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("ROBOBRAIN_STARTER_KNOWLEDGE", "none")
    data = tmp_path / "data"
    listed = invoke(data, "learners", "--json")
    assert listed.exit_code == 0
    assert [r["name"] for r in json.loads(listed.stdout)] == default_registry().names()

    ran = invoke(data, "learn", "tpp", "--quick", "--json")
    assert ran.exit_code == 0, ran.output
    result = json.loads(ran.stdout)
    assert set(result["metrics"]) >= {"ndcg@1", "ndcg@3"} and "published" not in result
    assert json.loads(invoke(data, "feeds", "--json").stdout) == []  # nothing published

    pub = invoke(data, "learn", "tpp", "--quick", "--publish", "--json")
    assert pub.exit_code == 0, pub.output
    handles = json.loads(pub.stdout)["published"]["handles"]
    assert any(h.startswith("tpp.fragile@") for h in handles)
    got = invoke(data, "query", "--json", "fetch ({handle: 'fragile'}) -> ['HasTrajectory'] "
                 "-> (v:Parameters)")
    assert {v["handle"] for v in json.loads(got.stdout)["result"]} == {
        h for h in handles if h.startswith("tpp.fragile@")}

    table = invoke(data, "learn", "tpp", "--quick")
    assert table.exit_code == 0 and "ndcg@3" in table.stdout


def test_cli_unknown_producer_and_bad_input(tmp_path: Path) -> None:
    unknown = invoke(tmp_path / "data", "learn", "tppp", "--quick")
    assert unknown.exit_code == EXIT_NOT_FOUND and "did you mean 'tpp'" in unknown.stderr
    bad = invoke(tmp_path / "data", "learn", "tpp", "--quick", "--publish", "--server",
                 "http://127.0.0.1:9")
    assert bad.exit_code == 1 and "publishing to http://127.0.0.1:9 failed" in bad.stderr


def test_cli_set_overrides_a_configuration_key_and_refuses_a_bad_one(
        tmp_path: Path, monkeypatch) -> None:
    monkeypatch.setenv("ROBOBRAIN_STARTER_KNOWLEDGE", "none")
    data = tmp_path / "data"
    ran = invoke(data, "learn", "tpp", "--quick", "--json", "--set", "users=1",
                 "--set", "feedback=click-one-from-5")
    assert ran.exit_code == 0, ran.output
    config = json.loads(ran.stdout)["config"]
    assert config["users"] == 1 and config["feedback"] == "click-one-from-5"
    # the value reaches the producer: PlanIt checks the KB its contributors' labels come from
    missing = tmp_path / "no-such-kb.sqlite"
    planit = invoke(data, "learn", "planit", "--quick", "--set", f"label_kb={missing}")
    assert planit.exit_code == EXIT_INVALID and "label_kb" in planit.stderr
    assert not missing.exists()
    for bad, says in [("user=1", "no configuration key 'user'; its keys: algorithm"),
                      ("users=two", "users takes a int (default 2), and 'two' reads as a str"),
                      ("users", "expected KEY=VALUE")]:
        refused = invoke(data, "learn", "tpp", "--quick", "--set", bad)
        assert refused.exit_code == EXIT_INVALID and says in refused.stderr, refused.stderr
        assert "training" not in refused.stderr  # refused before any training started


def test_tpp_on_the_pybullet_world_publishes_the_planners_feature_layout() -> None:
    from planners.manipulation import FEATURE_NAMES
    from planners.manipulation.planner import FEATURES_ID

    producer = TPPProducer()
    config = {**producer.config(), "users": 1, "iterations_per_class": 1, "candidates": 3,
              "eval_contexts_per_class": 1}
    assert config["world"] == FEATURES_ID  # the full run learns on the planner's features
    model = producer.train(config)
    metrics = producer.evaluate(model)
    assert 0 <= metrics["ndcg@3"] <= 1
    pub = producer.publish(model.with_metrics(metrics))
    for node in pub.feed["nodes"]:
        if node["type"] == "Parameters":
            layout = node["props"]["feature_layout"]
            assert layout["features"] == FEATURES_ID
            assert layout["phi_O"]["shape"] == [6, 6, 4]
            assert 144 + layout["phi_E"]["dim"] == len(FEATURE_NAMES)


def test_publish_to_a_running_server_like_any_partner(live_server: str) -> None:
    from api.client import RoboBrainClient
    from learners import ClientSink

    producer = TPPProducer()
    model = producer.train(producer.config(quick=True))
    model = model.with_metrics(producer.evaluate(model))
    with RoboBrainClient(live_server) as client:
        done = publish(producer.publish(model), ClientSink(client))
        assert done.status == "applied"
        fragile = next(h for h in done.handles if h.startswith("tpp.fragile@"))
        answer = client.query("fetch ({handle: 'fragile'}) -> ['HasTrajectory'] -> (v)")
        [node] = [n for n in answer.nodes if n.handle == fragile]
        arrays = load_npz(client.media(node.props["media_key"]))
    ps = next(p for p in model.parameters if p.concept == "fragile")
    assert all(np.array_equal(arrays[k], v) for k, v in ps.arrays.items())


def test_client_sink_sets_the_trust_prior_with_an_admin_key_only(tmp_path: Path) -> None:
    import httpx
    from fixtures_api import KEYS, start_server, stop_server

    from api.client import RoboBrainClient
    from learners import ClientSink, ProducerError

    producer = TPPProducer()
    model = producer.train(producer.config(quick=True))
    pub = producer.publish(model.with_metrics(producer.evaluate(model)))
    env = {"ROBOBRAIN_API_KEYS": json.dumps(KEYS), "ROBOBRAIN_ANONYMOUS_ROLE": "read"}
    proc, url = start_server(tmp_path / "keyed", env=env)
    try:
        def trust() -> dict[str, float]:
            r = httpx.get(f"{url}/admin/trust", headers={"X-API-Key": "admin-key"})
            return r.json()["trust"]

        with RoboBrainClient(url, api_key="contrib-key") as client:
            strict = ClientSink(client, set_trust=True)
            with pytest.raises(ProducerError, match="admin role needed.*robobrain trust "
                                                    "learner:tpp 0.7"):
                strict.ensure_trust("learner:tpp", producer.trust_prior)
            sink = ClientSink(client)  # default: set it if the key may, else say why not
            assert publish(pub, sink).status == "applied"
            assert sink.trust_note == (
                "the API key may not set the trust of learner:tpp (403: admin role needed); an "
                "operator can run `robobrain trust learner:tpp 0.7`")
        assert "learner:tpp" not in trust()
        with RoboBrainClient(url, api_key="admin-key") as admin:
            sink = ClientSink(admin)
            publish(pub, sink)
            assert trust()["learner:tpp"] == pytest.approx(0.7)
            assert sink.trust_note == "learner:tpp trust prior set to 0.7"
            assert admin.set_trust("learner:tpp", 0.4)["trust"]["learner:tpp"] == 0.4
            publish(pub, sink)
            assert trust()["learner:tpp"] == pytest.approx(0.4)  # never overridden
            assert admin.trust() == trust()
            assert sink.trust_note == "learner:tpp keeps the trust 0.4 already set on the server"
    finally:
        stop_server(proc)
