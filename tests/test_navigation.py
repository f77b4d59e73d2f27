"""The navigation planner against a real ``robobrain serve``: affordances only through RQL,
Fig. 3.15-style scenes (a watching human and a TV, a sitting human), republishing changes the
path, the outcome moves the belief."""

from __future__ import annotations

import json
import math
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
from fixtures_api import start_server, stop_server

from api.client import RoboBrainClient
from learners import ClientSink, publish
from learners.planit.crowd import TRUE_MODEL
from learners.planit.model import Affordance
from learners.planit.producer import PlanItProducer, affordance_parameters
from learners.producer import Model
from planners.navigation.planner import MissingKnowledge, NavigationPlanner, PlannerError, render
from planners.navigation.scene import Activity, Furniture, Human, Scene

WATCH = Scene("fig315-watch", "living_room", 5.5, 5.0, (Furniture("tv", 5.4, 2.5, math.pi / 2),),
              (Human(1.5, 2.5, 0.0),), (Activity("watching", 0, 0),))
SIT = Scene("fig315-sit", "living_room", 5.5, 5.0, (Furniture("chair", 2.75, 2.5, 0.0),),
            (Human(2.75, 2.5, math.pi / 2),), (Activity("sitting", 0, 0),))  # faces +y


def publish_affordances(url: str, *affs: Affordance, trained_at: float) -> list[str]:
    """Publish affordances the way PlanItProducer lays them out, through the server."""
    producer = PlanItProducer()
    model = Model("planit", tuple(affordance_parameters(a, 0.05) for a in affs), {"seed": 0},
                  {"test": True}, trained_at)
    with RoboBrainClient(url) as rb:
        return list(publish(producer.publish(model), ClientSink(rb)).handles)


@pytest.fixture(scope="module")
def server(tmp_path_factory: pytest.TempPathFactory) -> Iterator[str]:
    proc, url = start_server(Path(tmp_path_factory.mktemp("nav")) / "data")
    try:
        yield url
    finally:
        stop_server(proc)


def _crossing(path: np.ndarray, axis: int, at: float) -> float:
    """Where the path crosses the line ``coordinate[axis] == at`` (the other coordinate)."""
    return float(path[np.argmin(np.abs(path[:, axis] - at)), 1 - axis])


def test_no_affordances_is_a_clear_error(server: str) -> None:
    with RoboBrainClient(server) as rb, pytest.raises(MissingKnowledge, match="watching"):
        NavigationPlanner(rb).plan(WATCH, (3.2, 0.4), (3.2, 4.6))


def test_the_path_avoids_the_space_between_a_watching_human_and_the_tv(server: str) -> None:
    [handle] = publish_affordances(server, TRUE_MODEL.affordances["watching"],
                                   trained_at=1_800_000_000.0)
    with RoboBrainClient(server) as rb:
        plan = NavigationPlanner(rb).plan(WATCH, (3.2, 0.4), (3.2, 4.6))
        heat = rb.query("fetch ({handle: 'watching'}) -> ['SpatiallyDistributedAs'] -> "
                        "(v:Heatmap)").value
    assert plan.used == {"watching": handle}
    assert [n["props"]["parameters"] for n in heat] == [handle]
    assert _crossing(plan.path, 1, 2.5) < WATCH.humans[0].x  # behind the human, not between


def test_passes_behind_a_sitting_human_and_republishing_changes_the_path(server: str,
                                                                         tmp_path: Path) -> None:
    front_is_bad = TRUE_MODEL.affordances["sitting"]  # mu_h 0: the space ahead of the human
    publish_affordances(server, front_is_bad, trained_at=1_800_000_100.0)
    with RoboBrainClient(server) as rb:
        planner = NavigationPlanner(rb)
        plan = planner.plan(SIT, (0.4, 2.5), (5.1, 2.5))
        assert _crossing(plan.path, 0, 2.75) < 2.5  # behind (the human faces +y)
        render(plan, tmp_path / "sit.png")
        assert (tmp_path / "sit.png").read_bytes()[:4] == b"\x89PNG"
        back_is_bad = Affordance("sitting", math.pi, 2.0, dist_mean=0.5, dist_std=0.25)
        [newer] = publish_affordances(server, back_is_bad, trained_at=1_800_000_200.0)
        again = planner.plan(SIT, (0.4, 2.5), (5.1, 2.5))
    assert again.used == {"sitting": newer}
    assert _crossing(again.path, 0, 2.75) > 2.5  # now in front


def test_the_outcome_is_posted_as_feedback_on_the_parameters_used(server: str) -> None:
    publish_affordances(server, TRUE_MODEL.affordances["watching"], trained_at=1_800_000_300.0)
    with RoboBrainClient(server) as rb:
        planner = NavigationPlanner(rb)
        far = planner.act(planner.plan(WATCH, (3.2, 0.4), (5.0, 0.6)))  # far from the human
        [handle] = far.used.values()
        assert far.outcome == "success"
        before = far.feedback[handle]
        close = planner.act(planner.plan(WATCH, (3.2, 0.4), (3.2, 4.6)))  # squeezes behind
    assert close.outcome == "failure" and close.feedback[handle] < before


def test_bad_start_and_bad_parameters_are_refused_by_name(server: str) -> None:
    with RoboBrainClient(server) as rb:
        planner = NavigationPlanner(rb)
        with pytest.raises(PlannerError, match="start .* is not in free space"):
            planner.plan(WATCH, (1.5, 2.5), (3.2, 4.6))
        inside_tv = (5.4, 2.5)
        with pytest.raises(PlannerError, match="goal .* is not in free space"):
            planner.plan(WATCH, (3.2, 0.4), inside_tv)
        moved = planner.plan(WATCH, (3.2, 0.4), inside_tv, snap_m=2.0)
        assert np.hypot(*(moved.path[-1] - inside_tv)) < 1.0
    with pytest.raises(PlannerError, match="resolution"):
        NavigationPlanner(None, resolution=5.0)  # type: ignore[arg-type]


def test_cli_plans_a_scene_file_writes_the_png_and_reports(server: str, tmp_path: Path) -> None:
    from typer.testing import CliRunner

    from api.cli import app
    from planners.navigation.scene import save_scene

    publish_affordances(server, TRUE_MODEL.affordances["watching"], trained_at=1_800_000_400.0)
    scene = save_scene(WATCH, tmp_path / "watch.json")
    png = tmp_path / "nav.png"
    run = CliRunner().invoke(app, ["plan", "navigation", str(scene), "--start", "3.2", "0.4",
                                   "--goal", "3.2", "4.6", "--server", server, "--png",
                                   str(png), "--json"])
    assert run.exit_code == 0, run.output
    summary = json.loads(run.stdout)
    assert summary["parameters"]["watching"].startswith("planit.watching@")
    assert summary["outcome"] in ("success", "failure") and png.read_bytes()[:4] == b"\x89PNG"
    bad = tmp_path / "bad.json"
    bad.write_text("[]")
    run = CliRunner().invoke(app, ["plan", "navigation", str(bad), "--server", server])
    assert run.exit_code == 2 and "expected a JSON object" in run.output
