"""The manipulation world, its candidates and the features of section 2.5 (real pybullet and
OMPL, DIRECT mode)."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from planners.manipulation import (
    ATTRIBUTES,
    DIM,
    FEATURE_NAMES,
    TASK_CLASSES,
    Context,
    attribute_feed,
    features,
    make_context,
    sample_candidates,
    split,
    world_for,
)
from planners.manipulation.execute import execute
from planners.manipulation.render import render
from planners.manipulation.sampler import N_WAYPOINTS


@pytest.fixture(scope="module")
def scene() -> tuple[Context, list[np.ndarray]]:
    ctx = make_context("environment", 1, held="knife")
    return ctx, [c.joints for c in sample_candidates(world_for(ctx), 5, seed=2)]


def test_contexts_are_deterministic_and_cover_the_three_task_classes() -> None:
    for cls in TASK_CLASSES:
        a, b = make_context(cls, 4), make_context(cls, 4)
        assert a == b and a != make_context(cls, 5)
        assert Context.from_dict(a.to_dict()) == a
    assert make_context("human", 0).human is not None
    assert make_context("manipulation", 0).human is None


def test_bad_context_arguments_say_what_is_known() -> None:
    with pytest.raises(ValueError, match="unknown task class 'kitchen'.*manipulation"):
        make_context("kitchen", 0)
    with pytest.raises(ValueError, match="unknown object 'sword'"):
        make_context("human", 0, held="sword")
    with pytest.raises(ValueError, match="unknown attribute.*'slimy'"):
        make_context("human", 0).with_attributes({"knife": {"slimy"}})
    good = make_context("human", 0).to_dict()
    with pytest.raises(ValueError, match=r"context.objects\[1\]: unknown object 'anvil'"):
        Context.from_dict({**good, "objects": [good["objects"][0], ["anvil", 0.0, 0.0, 0.0]]})
    with pytest.raises(ValueError, match=r"context: missing field\(s\) \['goal'\]"):
        Context.from_dict({k: v for k, v in good.items() if k != "goal"})
    with pytest.raises(ValueError, match="context.start: expected"):
        Context.from_dict({**good, "start": [5.0, 0.0]})


def test_candidates_are_collision_free_diverse_and_deterministic(scene) -> None:
    ctx, cands = scene
    world = world_for(ctx)
    assert all(c.shape == (N_WAYPOINTS, 7) for c in cands)
    assert all(world.is_valid(q) for c in cands for q in c)
    assert np.allclose(cands[0][0], world.q_start) and np.allclose(cands[0][-1], world.q_goal)
    spread = [np.abs(a - b).mean() for i, a in enumerate(cands) for b in cands[i + 1:]]
    assert min(spread) > 0.01  # no two candidates are the same
    again = [c.joints for c in sample_candidates(world, 5, seed=2)]
    assert all(np.array_equal(a, b) for a, b in zip(cands, again, strict=True))


def test_feature_dimensions_and_names(scene) -> None:
    ctx, cands = scene
    phi = features(ctx, cands[0])
    assert phi.shape == (DIM,) == (219,) and len(FEATURE_NAMES) == DIM
    assert len(set(FEATURE_NAMES)) == DIM and np.isfinite(phi).all()
    phi_o, phi_e = split(phi)
    assert phi_o.shape == (len(ATTRIBUTES), len(ATTRIBUTES), 4) and phi_e.shape == (75,)
    blocks = [n.split(".")[1] for n in FEATURE_NAMES[144:]]
    assert (blocks.count("robot"), blocks.count("object"), blocks.count("env")) == (27, 28, 20)
    # a sharp knife passes a vase and a glass: only the (fragile, sharp) cell can be set
    i = ATTRIBUTES.index
    total = sum(split(features(ctx, y))[0] for y in cands)
    assert total[:, [j for j in range(6) if j != i("sharp")]].sum() == 0
    assert total[i("fragile"), i("sharp")].sum() > 0


def test_translating_the_whole_scene_leaves_the_features_unchanged(scene) -> None:
    ctx, cands = scene
    moved = ctx.translated(0.7, -0.4, 0.25)
    for y in cands[:3]:
        a, b = features(ctx, y), features(moved, y)
        assert np.allclose(a[:144], b[:144], atol=1e-5)
        assert np.allclose(a[144:], b[144:], atol=1e-4)


def test_features_are_deterministic_and_follow_the_attributes(scene) -> None:
    ctx, cands = scene
    assert np.array_equal(features(ctx, cands[1]), features(ctx, cands[1]))
    # attributes from nowhere: no object-object interactions are scored
    bare = ctx.with_attributes({})
    assert not features(bare, cands[1])[:144].any()
    assert np.array_equal(features(bare, cands[1])[144:], features(ctx, cands[1])[144:])


def test_feature_input_errors(scene) -> None:
    ctx, _ = scene
    with pytest.raises(ValueError, match="at least 6 waypoints x 7 joint angles.*\\(4, 7\\)"):
        features(ctx, np.zeros((4, 7)))


def test_attribute_feed_uses_the_published_handles() -> None:
    feed = attribute_feed()
    edges = {(e["src"], e["dst"]) for e in feed["edges"]}
    assert ("egg", "fragile") in edges and ("knife", "sharp") in edges
    attrs = {n["handle"] for n in feed["nodes"] if n["type"] == "Attribute"}
    assert attrs == set(ATTRIBUTES)


def test_execution_outcomes_collision_spill_and_danger() -> None:
    ctx = make_context("manipulation", 2, held="glass")
    world = world_for(ctx)
    still = np.repeat(world.q_start[None], 8, axis=0)
    ok = execute(world, still)
    assert ok.success and ok.reason == "ok" and ok.max_tilt_deg < 1.0
    # turn the last wrist joint's neighbour: the glass of water tips over
    tipped = still.copy()
    tipped[4:, 5] += 1.0
    spilled = execute(world, tipped)
    assert not spilled.success and spilled.reason.startswith("spill: the glass tilted")
    assert spilled.verdict == "failure"
    # the same tilt with a dry object is fine
    dry = make_context("manipulation", 2, held="egg")
    assert execute(world_for(dry), tipped).success
    # swing the shoulder down into the table
    down = still.copy()
    down[4:, 1] += 1.2
    crash = execute(world, down)
    assert not crash.success and crash.reason.startswith("collision")
    # a knife near the human: danger once the safe distance exceeds the closest pass
    knife = make_context("human", 1, held="knife")
    kw = world_for(knife)
    path = sample_candidates(kw, 1, seed=0)[0].joints
    safe = execute(kw, path)
    assert safe.min_human_distance is not None and safe.min_human_distance > 0
    danger = execute(kw, path, human_safe_distance=safe.min_human_distance + 0.05)
    assert not danger.success and danger.reason.startswith("danger: the sharp knife")


def test_render_writes_a_png_of_the_scene(scene, tmp_path) -> None:
    ctx, cands = scene
    path = render(ctx, cands[:3], tmp_path / "scene.png", size=(160, 120))
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n" and data[12:16] == b"IHDR"
    assert int.from_bytes(data[16:20], "big") == 160 and int.from_bytes(data[20:24], "big") == 120


def test_layout_matches_the_indices_the_coactive_learners_use() -> None:
    # learners/coactive reads these phi_E positions by index (users' shared preferences,
    # Manual baseline): the names here must sit exactly there
    from learners.coactive.world import CLEAR, LIFT, OSC_HIGH, UPRIGHT

    e = [n.removeprefix("E.") for n in FEATURE_NAMES[144:]]
    assert [e[i] for i in UPRIGHT] == [f"object.t{k}.cos_max_deviation" for k in (1, 2, 3)]
    assert [e[i] for i in LIFT] == [f"env.t{k}.min_vertical_below" for k in (1, 2, 3)]
    assert [e[i] for i in CLEAR] == [f"env.t{k}.min_horizontal" for k in (1, 2, 3)]
    assert all(e[i].startswith("object.t") and e[i].endswith("_high") for i in OSC_HIGH)
    assert FEATURE_NAMES[(ATTRIBUTES.index("fragile") * 6 + ATTRIBUTES.index("sharp")) * 4 + 3] \
        == "O[fragile,sharp].below"


def test_no_binding_leak_report_at_exit_after_the_engine_froze_the_heap(tmp_path) -> None:
    # the engine's bulk loads gc.freeze() the heap; OMPL's bindings must still be freed at
    # exit, or nanobind prints ~1,600 lines over the end of the output (pytest's summary)
    code = ("import planners.manipulation\n"
            "from engine.runtime import Engine\nfrom engine.settings import Settings\n"
            f"e = Engine(Settings(data_dir={str(tmp_path)!r}, starter_knowledge='none'))\n"
            "e.close()\n")
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True,
                          timeout=120, cwd=Path(__file__).resolve().parent.parent)
    assert done.returncode == 0, done.stderr
    assert "leaked" not in done.stderr


def test_validity_checker_refuses_arm_self_collision(scene) -> None:
    # the wrist folded back onto the forearm, clear of the table and every object
    # (found by sampling the joint limits: joint 6 near its 2.09 rad limit)
    ctx, cands = scene
    world = world_for(make_context("human", 5))
    folded = np.array([0.36, -0.89, -0.52, 1.33, 0.75, 1.92, -0.8])
    assert not world.is_valid(folded)
    assert world.self_collision() == (4, 6)
    assert world.is_valid(world.q_start) and world.self_collision() is None
    out = execute(world, np.stack([folded, folded]))
    assert not out.success and "itself (arm links 4 and 6)" in out.reason
    scene_world = world_for(ctx)
    assert all(scene_world.self_collision() is None for c in cands for q in c
               if scene_world.is_valid(q))


def test_waypoint_correction_is_a_joint_space_edit_checked_in_pybullet(scene) -> None:
    from planners.manipulation.correction import CorrectionError, correct_waypoint

    ctx, cands = scene
    world = world_for(ctx)
    top, other = cands[0], cands[2]
    q = top[12] + 0.5 * (other[12] - top[12])
    edited = correct_waypoint(world, top, 12, q)
    assert edited.shape == top.shape and np.allclose(edited[12], q)
    moved = np.abs(edited - top).max(axis=1) > 1e-12
    assert moved[12] and not moved[:8].any() and not moved[17:].any()  # neighbours follow
    assert all(world.is_valid(c) for c in edited)
    assert not np.allclose(features(ctx, edited), features(ctx, top))  # re-featurized
    into_table = np.clip(top[12] + np.array([0, 1.0, 0, 1.0, 0, 0, 0]), world.lower,
                         world.upper)
    with pytest.raises(CorrectionError, match="moving waypoint 12 there puts the arm"):
        correct_waypoint(world, top, 12, into_table)
    with pytest.raises(CorrectionError, match="waypoint index 0 cannot be moved: use 1..28"):
        correct_waypoint(world, top, 0, q)
    with pytest.raises(CorrectionError, match=r"q\[2\] = 9.000 rad is outside joint 2"):
        correct_waypoint(world, top, 12, np.where(np.arange(7) == 2, 9.0, q))
