"""PlanIt (ch. 3): scenes, the affordance equations by hand, EM recovery, the table's protocol
and the producer's published props, on tiny configurations."""

from __future__ import annotations

import json
import math
from pathlib import Path

import numpy as np
import pytest
from scipy import integrate

from learners.planit.crowd import TRUE_MODEL, Crowd, sample_trajectories
from learners.planit.em import fit_em, recovery_error, sra_kappa
from learners.planit.experiments import (
    BASELINES,
    DIST_MAX_GRID,
    ETA_0_GRID,
    label_dataset,
    misclassification,
    ndcg,
    run_table,
    select_settings,
)
from learners.planit.model import (
    Affordance,
    AffordanceModel,
    activity_features,
    beta_pdf,
    canonical_heatmap,
    vonmises_pdf,
)
from learners.planit.producer import PlanItProducer
from planners.navigation.scene import (
    ACTIVITIES,
    Activity,
    Furniture,
    Human,
    Scene,
    SceneError,
    load_scene,
    make_dataset,
    make_scene,
    save_dataset,
)


def watching_scene() -> Scene:
    """A human at (1, 2) watching a TV at (4, 2) (Fig. 3.15 style)."""
    return Scene("watch", "living_room", 5.0, 4.0, (Furniture("tv", 4.0, 2.0, math.pi / 2),),
                 (Human(1.0, 2.0, 0.0),), (Activity("watching", 0, 0),))


def test_dataset_is_112_rooms_deterministic_and_round_trips_as_scene_files(tmp_path: Path
                                                                           ) -> None:
    scenes = make_dataset(112, seed=0)
    assert len(scenes) == 112 and {s.kind for s in scenes} == {"bedroom", "living_room"}
    assert make_dataset(112, seed=0) == scenes and make_dataset(112, seed=1) != scenes
    kinds = {a.kind for s in scenes for a in s.activities}
    assert kinds == set(ACTIVITIES)
    per_kind = {k: np.mean([len(s.activities) for s in scenes if s.kind == k])
                for k in ("bedroom", "living_room")}
    assert per_kind["bedroom"] > per_kind["living_room"]  # as in the chapter's data set
    paths = save_dataset(scenes[:5], tmp_path)
    assert [load_scene(p) for p in paths] == scenes[:5]
    assert paths[0].read_bytes() == save_dataset(scenes[:1], tmp_path / "again")[0].read_bytes()


def test_bad_scene_files_are_refused_by_name(tmp_path: Path) -> None:
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(SceneError, match="not readable JSON"):
        load_scene(bad)
    d = make_scene("bedroom", 1).to_dict()
    d["activities"] = [["juggling", 0, 0]]
    bad.write_text(json.dumps(d))
    with pytest.raises(SceneError, match=r"activities\[0\].*juggling"):
        load_scene(bad)
    del d["humans"]
    bad.write_text(json.dumps(d))
    with pytest.raises(SceneError, match=r"missing field\(s\) \['humans'\]"):
        load_scene(bad)
    with pytest.raises(SceneError, match="does not exist"):
        load_scene(tmp_path / "nope.json")


def test_von_mises_and_beta_terms_are_densities() -> None:
    for mu, kappa in ((0.0, 0.5), (1.0, 4.0), (math.pi, 30.0)):
        area, _ = integrate.quad(lambda t, m=mu, k=kappa:
                                 float(vonmises_pdf(np.array([t]), m, k)[0]),
                                 -math.pi, math.pi, points=[mu], limit=200)
        assert area == pytest.approx(1.0, abs=1e-6)
    area, _ = integrate.quad(lambda d: float(beta_pdf(np.array([d]), 2.5, 1.4)[0]), 0, 1)
    assert area == pytest.approx(1.0, abs=1e-6)
    assert beta_pdf(np.array([-0.1, 1.2]), 2.0, 2.0).tolist() == [0.0, 0.0]


def test_waypoint_and_trajectory_cost_follow_eqs_3_2_3_5_by_hand() -> None:
    scene = watching_scene()
    a = Affordance("watching", 0.0, 2.0, 0.0, 3.0, 2.0, 3.0, eta=1.0)
    model = AffordanceModel({"watching": a}, eta_0=0.25)
    pt = np.array([[2.0, 2.5]])  # 1 m ahead of the human, 0.5 m to the side
    ang_h, ang_o = math.atan2(0.5, 1.0), -math.atan2(0.5, 2.0)
    d = 1.0 / 3.0
    vm = lambda t, k: math.exp(k * math.cos(t)) / (2 * math.pi * np.i0(k))  # noqa: E731
    beta = d * (1 - d) ** 2 / (math.gamma(2) * math.gamma(3) / math.gamma(5))
    psi = vm(ang_h, 2.0) * vm(ang_o, 3.0) * beta
    f = activity_features(scene, scene.activities[0], pt)
    assert float(a.density(f)[0]) == pytest.approx(psi, rel=1e-9)
    want = 0.2 * (1 / 20.0) + 0.8 * psi  # priors 0.25 : 1 normalised; background 1 / area
    assert float(model.waypoint_cost(scene, pt)[0]) == pytest.approx(want, rel=1e-9)
    two = np.array([[2.0, 2.5], [4.5, 3.5]])
    assert model.log_cost(scene, two) == pytest.approx(
        float(np.log(model.waypoint_cost(scene, two)).sum()))


def test_the_space_between_human_and_tv_costs_more_than_behind_the_human() -> None:
    scene = watching_scene()
    between, behind = np.array([[2.5, 2.0]]), np.array([[0.4, 2.0]])
    assert TRUE_MODEL.waypoint_cost(scene, between)[0] > 10 * TRUE_MODEL.waypoint_cost(
        scene, behind)[0]
    heat = canonical_heatmap(TRUE_MODEL.affordances["watching"])
    assert heat.shape == (64, 64) and heat.dtype == np.float32
    assert heat[32, 48] > heat[32, 16]  # ahead of the human (towards the object) > behind


def test_sra_kappa_inverts_the_mean_resultant_length() -> None:
    from scipy.special import i0e, i1e

    for kappa in (0.3, 1.0, 4.0, 20.0):
        r_bar = float(i1e(kappa) / i0e(kappa))
        assert sra_kappa(r_bar) == pytest.approx(kappa, rel=0.02)


def test_em_recovers_hidden_parameters_better_with_more_labels() -> None:
    scenes = make_dataset(40, seed=3)
    crowd = Crowd(seed=3)
    errors = []
    for n in (6, 40):
        data = [(s, np.vstack([crowd.label(s, t).bad_points()
                               for t in sample_trajectories(s, 12, 3)])) for s in scenes[:n]]
        res = fit_em(data, iterations=15)
        assert res.log_likelihood[-1] > res.log_likelihood[0]
        errors.append(recovery_error(res.model, TRUE_MODEL)["mean"])
    assert errors[1] < errors[0]
    with pytest.raises(ValueError, match="no bad-labelled waypoints"):
        fit_em([(scenes[0], np.zeros((0, 2)))])


def test_metrics_by_hand() -> None:
    # scores 5 > 3 > 1; costs order them perfectly, then reversed
    assert misclassification([0.1, 0.5, 0.9], [5, 3, 1]) == 0.0
    assert misclassification([0.9, 0.5, 0.1], [5, 3, 1]) == 1.0
    assert misclassification([1.0, 1.0], [5, 1]) == 0.5
    assert misclassification([1.0, 2.0], [3, 3]) is None
    assert ndcg([0.1, 0.5, 0.9], [5, 3, 1], 3) == pytest.approx(1.0)
    assert ndcg([0.9, 0.5, 0.1], [5, 3, 1], 1) == pytest.approx(1 / 5)


def test_learned_model_beats_chance_on_held_out_rooms() -> None:
    scenes = make_dataset(16, seed=5)
    labels = label_dataset(scenes, 10, Crowd(seed=5), 5)
    table = run_table(scenes, labels, folds=2, seed=5, inner_folds=2)
    for kind in ("bedroom", "living_room"):
        within = table[kind]["within"].miscls
        assert np.mean(within["Ours"]) < np.mean(within["Chance"])
        cross = table[kind]["cross"]
        assert set(cross.miscls) == set(within) == {"Chance", *BASELINES, "TPP", "Ours"}
        assert len(table[kind]["within"].chosen) == 2 and len(cross.chosen) == 1
        assert all(c.eta_0 in ETA_0_GRID and c.dist_max in DIST_MAX_GRID
                   for c in table[kind]["within"].chosen + cross.chosen)


class _Recording(dict):  # type: ignore[type-arg]
    """A labels mapping that remembers which scenes' labels were read."""

    def __init__(self, *args: object) -> None:
        super().__init__(*args)
        self.read: set[str] = set()

    def __getitem__(self, key: str) -> list:  # type: ignore[type-arg]
        self.read.add(key)
        return super().__getitem__(key)


def test_nested_selection_reads_only_the_training_rooms_labels() -> None:
    scenes = make_dataset(12, seed=4)
    labels = _Recording(label_dataset(scenes, 8, Crowd(seed=4), 4))
    train = [s for s in scenes if s.kind == "bedroom"]
    sel = select_settings(train, labels, folds=2, iterations=5)
    assert labels.read == {s.name for s in train}
    assert sel.eta_0 in ETA_0_GRID and sel.dist_max in DIST_MAX_GRID
    assert 0.0 <= sel.inner_miscls <= 1.0
    # a different training set can choose differently, and both come from the grids only
    again = select_settings(train, labels, folds=2, iterations=5, eta_0_grid=(0.3,),
                            dist_max_grid=(0.6,))
    assert (again.eta_0, again.dist_max) == (0.3, 0.6)
    with pytest.raises(ValueError, match="at least 2 training scenes"):
        select_settings(train[:1], labels)


def test_the_distance_cap_is_a_parameter_of_em() -> None:
    scenes = make_dataset(8, seed=2)
    labels = label_dataset(scenes, 8, Crowd(seed=2), 2)
    data = [(s, np.vstack([lab.bad_points() for lab in labels[s.name]])) for s in scenes]
    for cap in (0.3, 2.0):
        model = fit_em(data, eta_0=0.05, iterations=5, dist_max=cap).model
        assert all(model.affordances[k].dist_mean <= cap + 1e-12
                   for k in ("reaching", "sitting", "working", "relaxing"))
    tight = fit_em(data, eta_0=0.05, iterations=5, dist_max=0.3).model
    assert any(tight.affordances[k].dist_mean == 0.3 for k in ("sitting", "working"))
    with pytest.raises(ValueError, match="dist_max must be > 0"):
        fit_em(data, dist_max=0.0)


def test_producer_publishes_named_parameters_in_props() -> None:
    producer = PlanItProducer()
    model = producer.train(producer.config(quick=True))
    metrics = producer.evaluate(model)
    assert set(metrics) == {"misclassification", "ndcg@3", "recovery_error"}
    pub = producer.publish(model.with_metrics(metrics))
    params = [n for n in pub.feed["nodes"] if n["type"] == "Parameters"]
    assert params and all(n["handle"].startswith("planit.") for n in params)
    for node in params:
        aff = Affordance.from_props(node["props"]["affordance"])
        assert aff.kind == node["props"]["concept"]
    assert {e["type"] for e in pub.feed["edges"]} == {"SpatiallyDistributedAs"}
    heat = {n["props"]["parameters"]: n for n in pub.feed["nodes"] if n["type"] == "Heatmap"}
    assert set(heat) == {n["handle"] for n in params}
    for node in params:  # the heatmap node shows a PNG and points at the npz's heatmap array
        png, npz = heat[node["handle"]]["media"]
        assert png["mime"] == "image/png" and png["show"] and png["key"] == \
            heat[node["handle"]]["props"]["png"]
        assert npz["key"] == node["props"]["media_key"] and not npz["show"]
        assert pub.media[png["key"]][:8] == b"\x89PNG\r\n\x1a\n"
        assert pub.mime[png["key"]] == "image/png"
    with pytest.raises(ValueError, match="kappa_h"):
        Affordance.from_props({**params[0]["props"]["affordance"], "kappa_h": "x"})


def test_the_heatmap_png_is_stored_as_image_media_and_reached_by_rql(tmp_path: Path) -> None:
    import rql
    from engine.media import open_media
    from engine.runtime import Engine
    from engine.settings import Settings
    from learners import KBSink, publish

    producer = PlanItProducer()
    model = producer.train(producer.config(quick=True))
    engine = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    try:
        media = open_media(engine.settings)
        done = publish(producer.publish(model), KBSink(engine, media))
        assert done.status == "applied"
        kind = model.parameters[0].concept
        [node] = rql.execute(engine.store, "fetch ({handle: $c}) -> ['SpatiallyDistributedAs'] "
                             "-> (v:Heatmap)", params={"c": kind})["result"]
        png_key = node["props"]["png"]
        assert node["media"][0] == png_key and media.stat(png_key).mime == "image/png"
        with media.open(png_key) as f:
            assert f.read()[:4] == b"\x89PNG"
        # the same model publishes the same PNG bytes: the same feed, nothing new
        again = publish(producer.publish(model), KBSink(engine, media))
        assert again.feed_id == done.feed_id and not again.created
    finally:
        engine.close()


def test_tpp_baseline_features_and_perceptron_update() -> None:
    from learners.planit.experiments import TPPBaseline, tpp_features

    scene = watching_scene()
    between = np.column_stack([np.full(20, 2.0), np.linspace(0.5, 3.5, 20)])
    behind = np.column_stack([np.full(20, 0.5), np.linspace(0.5, 3.5, 20)])
    f_between, f_behind = tpp_features(scene, between), tpp_features(scene, behind)
    assert f_between[10:13].sum() > 0 and f_behind[10:13].sum() == 0  # on the edge, or not
    scenes = make_dataset(8, seed=2)
    labels = label_dataset(scenes, 8, Crowd(seed=2), 2)
    one = TPPBaseline(scenes[:1], labels, rounds=1, seed=0)
    labs = labels[scenes[0].name]
    phis = np.array([tpp_features(scenes[0], lab.trajectory.points[
        np.linspace(0, len(lab.trajectory.points) - 1, 40).round().astype(int)]) for lab in labs])
    diffs = [phis[i] - phis[j] for i in range(len(labs)) for j in range(len(labs))
             if labs[i].score > labs[j].score]
    assert not one.w.any() if not diffs else any(np.allclose(one.w, d) for d in diffs)


def test_plan_scenes_writes_seed_0_rooms_matching_the_committed_checksums(tmp_path: Path
                                                                          ) -> None:
    from typer.testing import CliRunner

    from api.cli import app
    from planners.navigation.scene import MANIFEST, check_manifest

    assert not (Path(__file__).resolve().parent.parent / "bench" / "results" /
                "planit_scenes").exists()  # generated on demand, not committed
    run = CliRunner().invoke(app, ["plan", "scenes", str(tmp_path / "rooms")])
    assert run.exit_code == 0, run.output
    assert "112 checksums match" in run.output
    scenes = {s.name: s for s in make_dataset(112, seed=0)}
    files = sorted((tmp_path / "rooms").glob("*.json"))
    assert len(files) == 112 and all(load_scene(f) == scenes[f.stem] for f in files)
    assert len(MANIFEST.read_text().splitlines()) == 112
    files[3].write_text(files[3].read_text().replace('"seed"', '"seed" ', 1))
    with pytest.raises(SceneError, match=f"{files[3].name}: checksum differs"):
        check_manifest(tmp_path / "rooms")
    files[3].unlink()
    with pytest.raises(SceneError, match="missing"):
        check_manifest(tmp_path / "rooms")
    run = CliRunner().invoke(app, ["plan", "scenes", str(tmp_path / "few"), "--rooms", "6",
                                   "--seed", "3"])
    assert run.exit_code == 0 and len(list((tmp_path / "few").glob("*.json"))) == 6
    run = CliRunner().invoke(app, ["plan", "scenes", str(tmp_path / "one"), "--rooms", "1"])
    assert run.exit_code == 2 and "at least 2 environments" in run.output
