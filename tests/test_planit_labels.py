"""PlanIt labelling through the API (chapter 3's site): trajectories published with their
images, a contributor's segment labels stored as ``label`` KB documents, bad input refused
with nothing stored, and the labels read back from the KB by the EM learner."""

from __future__ import annotations

import time
from typing import Any

import numpy as np
import pytest
from fastapi.testclient import TestClient

from engine.media import open_media
from engine.runtime import Engine
from engine.settings import Settings
from learners import KBSink, publish
from learners.planit.em import fit_em
from learners.planit.labelling import kb_labels, labelling_publication
from learners.planit.producer import PlanItProducer
from learners.producer import ProducerError
from planners.navigation.scene import make_dataset


@pytest.fixture
def tasks(api_settings: Settings, seeded_engine: Engine) -> list[str]:
    """Published before the app starts (the test asks for it first): one builder at a time."""
    pub = labelling_publication(make_dataset(2, seed=3), per_scene=2, seed=3)
    done = publish(pub, KBSink(seeded_engine, open_media(api_settings)))
    assert done.status == "applied"
    return list(done.handles)


def _label(client: TestClient, trajectory: str, labels: list[str], **extra: Any) -> Any:
    return client.post("/labels", json={"trajectory": trajectory, "labels": labels, **extra})


def test_labels_posted_through_the_api_reach_the_em_learner(tasks: list[str],
                                                           client: TestClient,
                                                           seeded_engine: Engine) -> None:
    listed = client.get("/labels/tasks").json()
    assert listed["labels"] == ["bad", "neutral", "good"]
    assert sorted(t["trajectory"] for t in listed["tasks"]) == sorted(tasks)
    first = listed["tasks"][0]
    image = client.get(f"/media/{first['image']}")
    assert image.status_code == 200 and image.content[:4] == b"\x89PNG"
    posted = {}
    for i, t in enumerate(listed["tasks"]):
        labels = ["good"] * t["segments"]
        labels[i % t["segments"]] = "bad"
        r = _label(client, t["trajectory"], labels, contributor="ada")
        assert r.status_code == 200 and r.json()["status"] == "applied", r.text
        assert r.json()["contributor"] == "ada"
        posted[t["trajectory"]] = labels
    # ada changes her mind on one trajectory: the newer label replaces the older
    again = ["neutral"] * first["segments"]
    again[-1] = "bad"
    assert _label(client, first["trajectory"], again, contributor="ada").status_code == 200
    posted[first["trajectory"]] = again
    stored = client.get("/labels", params={"trajectory": first["trajectory"]}).json()["labels"]
    assert [s["labels"] for s in stored] == [stored[0]["labels"], again]

    contributed = kb_labels(seeded_engine.kb)
    assert contributed.contributors == ("ada",) and len(contributed) == len(tasks)
    got = {lab.trajectory.points.tobytes(): lab.labels for labs in contributed.labels.values()
           for lab in labs}
    nodes = seeded_engine.store.get_nodes(tasks)
    for handle, labels in posted.items():
        pts = np.asarray(nodes[handle].props["points"], float)
        assert got[pts.tobytes()] == tuple(labels)
    data = contributed.em_data()
    expected = sum(len(lab.bad_points()) for labs in contributed.labels.values() for lab in labs)
    assert expected > 0 and sum(len(p) for _, p in data) == expected
    result = fit_em(data, eta_0=0.2, iterations=5)
    assert result.waypoints == expected and np.isfinite(result.log_likelihood).all()

    # the producer (robobrain learn planit) trains on them beside the simulated crowd
    producer = PlanItProducer()
    config = producer.config(quick=True)
    alone = producer.train(config)
    both = producer.train({**config, "label_kb": str(seeded_engine.kb.path)})
    assert both.data["contributed"] == {"labels": len(tasks), "contributors": 1,
                                        "rooms": len(contributed.scenes),
                                        "bad_waypoints": expected}
    assert both.data["bad_waypoints"] == alone.data["bad_waypoints"] + expected
    assert both.data["train_environments"] == alone.data["train_environments"] + len(
        contributed.scenes)
    with pytest.raises(ProducerError, match="label_kb must be the path"):
        producer.train({**config, "label_kb": "/nonexistent/kb.sqlite"})


def test_bad_labels_are_refused_with_what_to_fix_and_store_nothing(tasks: list[str],
                                                                  client: TestClient,
                                                                  seeded_engine: Engine) -> None:
    kb = seeded_engine.kb
    before = len(kb.list_documents(kind="label"))
    segments = client.get("/labels/tasks").json()["tasks"][0]["segments"]
    r = _label(client, tasks[0], ["bad"] * (segments + 1))
    assert r.status_code == 422 and f"for the {segments} segments" in r.json()["error"]["message"]
    r = _label(client, tasks[0], ["awful"] * segments)
    assert r.status_code == 422
    r = _label(client, "planit.trajectory.nowhere@0", ["bad"])
    assert r.status_code == 404 and "GET /labels/tasks" in r.json()["error"]["message"]
    r = _label(client, "human", ["bad"])  # a node, but not a trajectory
    assert r.status_code == 404
    assert len(kb.list_documents(kind="label")) == before
    # a label written into the KB by another path is checked at the builder
    bad = {"trajectory": tasks[0], "contributor": "bob", "labels": ["bad", "good"],
           "segments": [[0, 3]], "points": [[0, 0], [1, 1], [2, 2]],
           "scene": {"format": "robobrain.planit.scene/1", "name": "x"}}
    sub = kb.submit("label", bad, source="user:bob")
    deadline = time.monotonic() + 30  # the app's builder applies it
    while (doc := kb.get(sub.id)) is not None and doc.status == "queued" and \
            time.monotonic() < deadline:
        time.sleep(0.05)
    assert doc is not None and doc.status == "rejected"
    assert "2 labels for 1 segments" in (doc.reason or "")
    assert len(kb_labels(kb)) == 0  # a rejected label never reaches the learner


def test_no_tasks_published_is_an_empty_list(client: TestClient) -> None:
    assert client.get("/labels/tasks").json()["tasks"] == []
    assert client.get("/labels").json()["labels"] == []


def test_cli_publishes_labelling_tasks_into_the_kb(tmp_path: Any) -> None:
    from typer.testing import CliRunner

    from api.cli import app
    from api.runtime import open_engine

    data = tmp_path / "data"
    run = CliRunner().invoke(app, ["--data-dir", str(data), "plan", "labelling", "--rooms", "2",
                                   "--per-room", "1", "--seed", "1"])
    assert run.exit_code == 0, run.output
    assert "published 2 trajectories to label" in run.output
    engine = open_engine(Settings(data_dir=data, starter_knowledge="none"))
    try:
        edges = engine.store.neighbors("planit.labelling", types=["HasTrajectory"])
        nodes = engine.store.get_nodes([e.dst for e in edges])
        assert len(nodes) == 2 and {n.type for n in nodes.values()} == {"Trajectory"}
        media = open_media(engine.settings)
        for n in nodes.values():
            assert media.stat(n.props["image"]).mime == "image/png"
            assert media.stat(n.props["animation"]).mime == "image/gif"
            with media.open(n.props["animation"]) as f:
                assert f.read(6) == b"GIF89a"
            assert len(n.props["segments"]) == 5 and n.props["scene"]["name"]
    finally:
        engine.close()
    run = CliRunner().invoke(app, ["--data-dir", str(data), "plan", "labelling", "--per-room",
                                   "0"])
    assert run.exit_code == 2 and "per_scene >= 1" in run.output


def test_trajectory_pictures_are_deterministic_and_refuse_bad_waypoints() -> None:
    import io

    from PIL import Image

    from learners.planit.crowd import sample_trajectories
    from learners.planit.labelling import segments_of
    from learners.planit.render import trajectory_gif, trajectory_images

    scene = make_dataset(2, seed=5)[0]
    pts = sample_trajectories(scene, 1, 5)[0].points
    png, gif = trajectory_images(scene, pts, segments_of(len(pts)), frames=6)
    assert png[:4] == b"\x89PNG" and Image.open(io.BytesIO(gif)).n_frames == 6
    assert trajectory_gif(scene, pts, segments_of(len(pts)), frames=6) == gif  # same key
    with pytest.raises(ValueError, match=r"shape \(n >= 2, 2\)"):
        trajectory_images(scene, pts[:1], [(0, 1)])
    with pytest.raises(ValueError, match="frames >= 2"):
        trajectory_gif(scene, pts, [(0, len(pts))], frames=1)
