"""The manipulation planner against a real ``robobrain serve`` process: parameters only
through RQL (republishing changes the ranking), outcome feedback moves the belief."""

from __future__ import annotations

import hashlib
import io
import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from fixtures_api import start_server, stop_server
from typer.testing import CliRunner

from api.cli import app
from api.client import RoboBrainClient
from planners.manipulation import ATTRIBUTES, attribute_feed, make_context
from planners.manipulation.features import FEATURE_NAMES
from planners.manipulation.planner import ManipulationPlanner, PlannerError

LAYOUT = {"attributes": list(ATTRIBUTES),
          "phi_O": {"shape": [6, 6, 4], "axes": ["env_attribute", "object_attribute", "phi_oo"],
                    "phi_oo": ["dx", "dy", "dz", "below"]},
          "phi_E": {"dim": 75, "blocks": [["robot", 27], ["object", 28], ["object_env", 20]]},
          "features": "planners.manipulation"}


def publish_parameters(rb: RoboBrainClient, concept: str, w: np.ndarray, *,
                       trained_at: float, source: str = "learner:tpp",
                       layout: dict[str, Any] | None = None) -> str:
    """Publish one TPP Parameters node the way docs/learners.md lays it out: the npz in the
    media store by content key, then a native feed into the KB. Returns its handle."""
    buf = io.BytesIO()
    np.savez(buf, w_O=w[:144].reshape(6, 6, 4), w_E=w[144:])
    data = buf.getvalue()
    key = hashlib.sha256(data).hexdigest()
    assert rb.upload_media(data, filename="w.npz", mime="application/x-npz").key == key
    handle = f"tpp.{concept}@{key[:12]}"
    concept_type = "Concept" if concept == "any_object" else "Attribute"
    feed: dict[str, Any] = {
        "source": source, "source_version": "1", "feed_type": "Trajectory Parameters",
        "nodes": [{"handle": concept, "name": concept, "type": concept_type},
                  {"handle": handle, "name": f"tpp {concept}", "type": "Parameters",
                   "media": [{"key": key, "mime": "application/x-npz"}],
                   "props": {"learner": "tpp", "version": "1", "concept": concept,
                             "trained_at": trained_at, "media_key": key,
                             "feature_layout": layout or LAYOUT,
                             "score": "sum_over_attributes"}}],
        "edges": [{"src": concept, "type": "HasTrajectory", "dst": handle}]}
    (doc,) = rb.submit_feed(feed)
    assert rb.wait_feed(doc).status == "applied"
    return handle


def weights(**named: float) -> np.ndarray:
    w = np.zeros(len(FEATURE_NAMES))
    for name, value in named.items():
        w[FEATURE_NAMES.index(name.replace("__", "."))] = value
    return w


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    proc, url = start_server(Path(tmp_path_factory.mktemp("planner")) / "data")
    try:
        with RoboBrainClient(url) as rb:
            (doc,) = rb.submit_feed(attribute_feed())
            assert rb.wait_feed(doc).status == "applied"
        yield url
    finally:
        stop_server(proc)


def test_the_ranking_follows_the_parameters_republished_in_robobrain(server: str) -> None:
    ctx = make_context("manipulation", 3, held="egg")
    with RoboBrainClient(server) as rb:
        planner = ManipulationPlanner(rb, n_candidates=6, seed=1)
        # fragile things stay low: penalize the egg's height above the surface below it
        low = weights(**{f"E__env__{t}__min_vertical_below": -1.0 for t in ("t1", "t2", "t3")})
        h1 = publish_parameters(rb, "fragile", low, trained_at=1.0)
        first = planner.plan(ctx)
        assert first.knowledge.attributes["egg"] == ["fragile"]
        assert [p.handle for p in first.knowledge.parameters] == [h1]
        assert len(first.top) == 3
        assert first.top[0].score >= first.top[1].score >= first.top[2].score
        # a newer version that prefers the opposite: RQL returns it, the ranking flips
        h2 = publish_parameters(rb, "fragile", -low, trained_at=2.0)
        second = planner.plan(ctx)
        assert [p.handle for p in second.knowledge.parameters] == [h2]
        # same candidates (same seed), opposite preference: the old favourite is not on top
        assert not np.array_equal(second.top[0].candidate.joints, first.top[0].candidate.joints)
        firsts = {r.candidate.joints.tobytes(): r.score for r in first.top}
        for r in second.top:
            if r.candidate.joints.tobytes() in firsts:
                assert r.score == pytest.approx(-firsts[r.candidate.joints.tobytes()])


def test_a_failure_outcome_lowers_the_belief_of_the_parameters_used(server: str) -> None:
    # a glass of water: parameters that reward tilting make the top trajectory spill
    ctx = make_context("manipulation", 5, held="glass")
    with RoboBrainClient(server) as rb:
        tilt = weights(**{f"E__object__{t}__cos_max_deviation": -5.0
                          for t in ("t1", "t2", "t3")})
        handle = publish_parameters(rb, "liquid", tilt, trained_at=1.0)
        planner = ManipulationPlanner(rb, n_candidates=6, seed=0)
        result = planner.plan(ctx)
        assert handle in [p.handle for p in result.knowledge.parameters]
        before = rb.node(handle).node.belief
        planner.act(result)
        assert result.outcome is not None and not result.outcome.success
        assert "spill" in result.outcome.reason
        after = rb.node(handle).node.belief
        assert after < before and result.feedback[handle] == pytest.approx(after)


def test_a_truncated_answer_is_refused_not_half_used(server: str) -> None:
    ctx = make_context("manipulation", 3, held="egg")
    with RoboBrainClient(server) as rb, \
            pytest.raises(PlannerError, match="truncated the answer about 'egg'.*limit"):
        ManipulationPlanner(rb, limit=2).retrieve(ctx)


def test_no_parameters_is_a_clear_error(server: str) -> None:
    ctx = make_context("manipulation", 0, held="cereal")  # no attributes, no any_object
    with RoboBrainClient(server) as rb, \
            pytest.raises(PlannerError,
                          match=r"no trajectory parameters for 'cereal' \(attributes \[\]\)"):
        ManipulationPlanner(rb).retrieve(ctx)


def test_cli_prints_the_top_three_writes_the_png_and_reports_feedback(server: str,
                                                                       tmp_path: Path) -> None:
    with RoboBrainClient(server) as rb:
        publish_parameters(rb, "sharp", weights(E__env__t2__min_horizontal=1.0), trained_at=1.0)
    png = tmp_path / "knife.png"
    runner = CliRunner()
    got = runner.invoke(app, ["plan", "manipulation", "--object", "knife", "--task", "human",
                              "--seed", "2", "--candidates", "4", "--server", server,
                              "--png", str(png), "--json"], catch_exceptions=False)
    assert got.exit_code == 0, got.output
    summary = json.loads(got.stdout)
    assert [r["rank"] for r in summary["top"]] == [1, 2, 3]
    assert summary["attributes"]["knife"] == ["sharp"]
    assert summary["attributes"]["human"] == ["fragile"]
    assert summary["outcome"]["reason"] and list(summary["feedback"]) == \
        [p["handle"] for p in summary["parameters"]]
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and summary["png"] == str(png)
    text = runner.invoke(app, ["plan", "manipulation", "--object", "knife", "--task", "human",
                               "--seed", "2", "--candidates", "4", "--server", server,
                               "--png", str(png), "--no-execute"], catch_exceptions=False)
    assert text.exit_code == 0 and "top three of 4 candidates" in text.stdout
    assert "feedback" not in text.stdout


def test_cli_input_errors_exit_with_what_is_known(server: str) -> None:
    runner = CliRunner()
    bad = runner.invoke(app, ["plan", "manipulation", "--object", "sword", "--server", server])
    assert bad.exit_code == 2 and "unknown object 'sword'" in bad.stderr
    assert "egg" in bad.stderr
    bad = runner.invoke(app, ["plan", "manipulation", "--task", "kitchen", "--server", server])
    assert bad.exit_code == 2 and "unknown task class 'kitchen'" in bad.stderr
    none = runner.invoke(app, ["plan", "manipulation", "--object", "cereal", "--task",
                               "environment", "--server", server])
    assert none.exit_code == 4 and "no trajectory parameters for 'cereal'" in none.stderr
    down = runner.invoke(app, ["plan", "manipulation", "--server", "http://127.0.0.1:9"])
    assert down.exit_code == 1 and "unreachable" in down.stderr


def test_parameters_of_another_feature_layout_are_refused_by_name(server: str) -> None:
    ctx = make_context("environment", 0, held="knife")
    with RoboBrainClient(server) as rb:
        bad = {**LAYOUT, "phi_E": {"dim": 80}}
        handle = publish_parameters(rb, "electronic", weights(), trained_at=1.0, layout=bad)
        phone = make_context("human", 0, held="phone")
        with pytest.raises(PlannerError, match=f"parameters {handle}: feature layout"):
            ManipulationPlanner(rb).retrieve(phone)
        assert ManipulationPlanner(rb).retrieve(ctx).parameters  # the knife is not affected


def test_failures_move_the_planner_to_the_version_that_works(server: str) -> None:
    # two versions for 'heavy': the newer one is used first; once robots report that it
    # fails, its belief drops below the older one's and RQL's answer makes the planner switch
    ctx = make_context("environment", 4, held="brick")
    with RoboBrainClient(server) as rb:
        old = publish_parameters(rb, "heavy", weights(E__env__t1__min_table=1.0), trained_at=1.0)
        new = publish_parameters(rb, "heavy", weights(E__env__t1__min_table=-1.0),
                                 trained_at=2.0)
        planner = ManipulationPlanner(rb, n_candidates=4)
        assert [p.handle for p in planner.retrieve(ctx).parameters] == [new]
        for _ in range(3):
            rb.feedback(verdict="failure", node=new, user="robot-2")
        chosen = planner.retrieve(ctx).parameters
        assert [p.handle for p in chosen] == [old]
        assert chosen[0].belief > rb.node(new).node.belief
