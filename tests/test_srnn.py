"""Structural-RNN (learners/srnn, docs/srnn.md): st-graphs stored in RoboBrain and read back
by RQL, the generic builder (factor sharing, summed edge features), the driver graph as the
Fusion-RNN, the motion data and protocol, the producer and its consumer. All tiny (seconds).
"""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import torch

from engine.media import open_media
from engine.runtime import Engine
from engine.settings import Settings
from learners import KBSink, publish
from learners.srnn.forecast import load_forecaster
from learners.srnn.model import SRNN, Normalized, hybrid, load_arrays, n_parameters
from learners.srnn.motion import clip_names, euler_error, frame_layout, load_clips
from learners.srnn.producer import SRNNProducer
from learners.srnn.stgraph import (
    STEdge,
    STGraph,
    STGraphError,
    STNode,
    activity_graph,
    driver_graph,
    motion_graph,
    read_stgraph,
    stgraph_feed,
)
from learners.srnn.train import forecast, noise_at


@pytest.fixture
def engine(tmp_path: Path) -> Iterator[Engine]:
    eng = Engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    yield eng
    eng.close()


def _store(engine: Engine, *graphs: STGraph) -> None:
    for g in graphs:
        engine.kb.submit("feed", stgraph_feed(g), source="srnn")
    engine.drain()


def test_three_st_graphs_read_by_rql_build_three_srnns(engine: Engine) -> None:
    specs = (motion_graph(), activity_graph(3), driver_graph())
    _store(engine, *specs)
    torch.manual_seed(0)
    for spec in specs:
        graph = read_stgraph(engine.store, spec.name)  # from the graph, no per-graph code
        assert graph == spec
        net = SRNN(graph, edge_fc=4, edge_hidden=4, node_hidden=4, node_fc=4)
        # one nodeRNN per node type with outputs, one edgeRNN per edge type
        assert sorted(net.node_rnns) == sorted(t for t, d in graph.node_types().items() if d)
        assert sorted(net.edge_rnns) == sorted(graph.edge_types())
        x = torch.randn(3, 6, net.dims)
        y, _ = net(x)
        assert y.shape == (3, 6, sum(n.dims for n in graph.nodes))
        # jointly trainable: one step moves every nodeRNN and edgeRNN
        loss = y.pow(2).mean()
        loss.backward()
        for name, p in net.named_parameters():
            assert p.grad is not None and p.grad.abs().sum() > 0, name


def test_edge_features_are_summed_over_same_type_neighbours() -> None:
    torch.manual_seed(1)
    net = SRNN(activity_graph(3), edge_fc=4, edge_hidden=4, node_hidden=4, node_fc=4)
    x = torch.randn(2, 5, net.dims)
    y, _ = net(x)
    a, b = net.columns["object_0"], net.columns["object_2"]
    swapped = x.clone()
    swapped[..., a[0]:a[1]], swapped[..., b[0]:b[1]] = x[..., b[0]:b[1]], x[..., a[0]:a[1]]
    y2, _ = net(swapped)
    h = net.columns["human"]
    # the human sees the sum over its objects: the order of the objects does not matter
    assert torch.allclose(y[..., h[0]:h[1]], y2[..., h[0]:h[1]], atol=1e-6)
    assert torch.allclose(y[..., a[0]:a[1]], y2[..., b[0]:b[1]], atol=1e-6)


def test_any_number_of_objects_shares_the_same_parameters() -> None:
    two = SRNN(activity_graph(2), edge_fc=4, edge_hidden=4, node_hidden=4, node_fc=4)
    five = SRNN(activity_graph(5), edge_fc=4, edge_hidden=4, node_hidden=4, node_fc=4)
    assert {k: v.shape for k, v in two.state_dict().items()} == \
        {k: v.shape for k, v in five.state_dict().items()}
    five.load_state_dict(two.state_dict())
    y, _ = five(torch.zeros(1, 3, five.dims))
    assert y.shape == (1, 3, five.dims)


def test_the_driver_st_graph_is_the_fusion_rnn() -> None:
    from learners.anticipation.models import build_rnn

    torch.manual_seed(2)
    frnn = build_rnn("frnn_el", 13, 5, list(range(9)), list(range(9, 13)), hidden=64,
                     fusion=64, road_hidden=64)
    srnn = SRNN(driver_graph(9, 4), outputs={"driver": 5}, edge_fc=0, edge_hidden=64,
                node_hidden=0, node_fc=64)  # section 5.4.3: FC(64)-softmax, LSTM(64)
    assert n_parameters(srnn) == n_parameters(frnn) == 45701
    f = frnn.state_dict()
    names = {"edge_rnns.driver_inside.lstm": "lstm_z", "edge_rnns.driver_outside.lstm":
             "lstm_x", "node_rnns.driver.fc": "fuse", "node_rnns.driver.out": "out"}
    mapped = {}
    for key, value in srnn.state_dict().items():
        prefix, leaf = key.rsplit(".", 1)
        assert f[f"{names[prefix]}.{leaf}"].shape == value.shape, key
        mapped[key] = f[f"{names[prefix]}.{leaf}"]
    srnn.load_state_dict(mapped)
    x = torch.randn(4, 6, 13)
    assert torch.allclose(srnn(x)[0], frnn(x)[0], atol=1e-6)  # same wiring, same outputs


@pytest.mark.parametrize(("graph", "match"), [
    (STGraph("g", (STNode("a", "t", 2), STNode("b", "t", 3)), ()), "same dims"),
    (STGraph("g", (STNode("a", "t", 2),), (STEdge("e", ("a", "zz")),)), "unknown node"),
    (STGraph("g", (STNode("a", "t", 2),), (STEdge("e", ("a", "a")),)), "temporal edge"),
    (STGraph("g", (STNode("a", "t", 2), STNode("b", "u", 2), STNode("c", "v", 2)),
             (STEdge("e", ("a", "b")), STEdge("e", ("a", "c")))), "one edgeRNN per edge"),
    (STGraph("G", (STNode("a", "t", 2),), ()), "lowercase"),
])
def test_a_bad_spec_says_what_to_fix(graph: STGraph, match: str) -> None:
    with pytest.raises(STGraphError, match=match):
        graph.check()
    with pytest.raises(STGraphError, match=match):
        stgraph_feed(graph)


def test_reading_a_missing_st_graph_says_how_to_store_it(engine: Engine) -> None:
    with pytest.raises(STGraphError, match="store it first"):
        read_stgraph(engine.store, "nowhere")


def test_motion_clips_follow_the_layout_of_the_st_graph() -> None:
    graph = motion_graph()
    assert len(clip_names()) == 15
    layout = frame_layout(graph)
    assert [n for n, _, _ in layout][:2] == ["spine", "spine"]
    assert sum(d for _, _, d in layout) == 28
    [walk] = load_clips(graph, ["walk"])
    assert walk.frames.shape == (150, 28) and walk.loops
    assert np.isfinite(walk.frames).all()
    # exponential maps of joint rotations: at most pi; the knee bends but does not spin
    assert np.abs(walk.frames).max() < np.pi + 1e-6
    assert euler_error(walk.frames[None], walk.frames[None], layout) == pytest.approx(
        np.zeros(150))
    bad = STGraph("bad", (STNode("spine", "spine", 5, {"joints": ["chest", "neck"]}),), ())
    with pytest.raises(STGraphError, match="dims is 5"):
        frame_layout(bad)


def test_the_noise_curriculum_steps_up_like_the_chapter() -> None:
    stds = [noise_at(i, 1000) for i in range(0, 1000, 50)]
    assert stds[0] == 0.0 and stds == sorted(stds) and max(stds) == 0.7
    assert noise_at(999, 1000) == 0.7 and noise_at(999, 1000, scale=0.5) == 0.35


def test_published_model_loads_by_rql_and_forecasts(engine: Engine) -> None:
    producer = SRNNProducer()
    model = producer.train(producer.config(quick=True))
    model = model.with_metrics(producer.evaluate(model))
    assert model.metrics["zero_velocity_error_80ms"] > 0
    media = open_media(engine.settings)
    publish(producer.publish(model), KBSink(engine, media))
    # the st-graph itself is in RoboBrain, next to its parameters
    assert read_stgraph(engine.store, "human_motion") == motion_graph()

    def fetch(key: str) -> bytes:
        with media.open(key) as f:
            return f.read()

    fc = load_forecaster(engine.store, fetch)
    [walk] = load_clips(motion_graph(), ["walk"])
    seed = walk.frames[:50]
    out = fc.forecast(seed, 10)
    assert out.shape == (10, 28)
    trained = SRNN(motion_graph(), **{k: model.config["sizes"][k] for k in
                                      ("edge_fc", "edge_hidden", "node_hidden", "node_fc")},
                   residual=True)
    trained = Normalized(trained, np.zeros(28), np.ones(28))
    load_arrays(trained, model.parameters[0].arrays)  # the training clips' mean / std too
    assert not np.allclose(trained.std.numpy(), 1.0)
    assert np.allclose(out, forecast(trained, seed[None], 10)[0])
    with pytest.raises(STGraphError, match="seed frames must be"):
        fc.forecast(np.zeros((50, 27)))
    with pytest.raises(STGraphError, match="robobrain learn srnn"):
        load_forecaster(engine.store, fetch, "driver")


def test_hybrid_takes_the_donors_leg_node_rnn() -> None:
    torch.manual_seed(3)
    a = SRNN(motion_graph(), edge_fc=4, edge_hidden=4, node_hidden=4, node_fc=4)
    b = SRNN(motion_graph(), edge_fc=4, edge_hidden=4, node_hidden=4, node_fc=4)
    h = hybrid(a, b, "leg")
    for key, value in h.state_dict().items():
        want = (b if key.startswith("node_rnns.leg.") else a).state_dict()[key]
        assert torch.equal(value, want), key
    with pytest.raises(STGraphError, match="no nodeRNN of type 'tail'"):
        hybrid(a, b, "tail")


def test_activity_episodes_have_consistent_ground_truth() -> None:
    from learners.srnn.activity import generate

    episodes = generate(30, seed=4)
    assert generate(30, seed=4)[0].frames.tolist() == episodes[0].frames.tolist()
    assert {e.affordance.shape[1] for e in episodes} <= {1, 2, 3, 4, 5}
    for e in episodes:
        k = e.affordance.shape[1]
        assert e.frames.shape == (12, 6 + 5 * k)
        for a, aff in zip(e.activity, e.affordance, strict=True):
            # the object worked on takes the sub-activity's affordance, the others stay put
            assert sorted(aff.tolist()) == sorted([0] * (k - 1) + [int(a)]) or a == 0
            assert a != 0 or not aff.any()


def test_one_srnn_serves_every_object_count() -> None:
    from learners.srnn.model import shared

    base = SRNN(activity_graph(5), outputs={"human": 6, "object": 6}, edge_fc=0,
                edge_hidden=4, node_hidden=4, node_fc=0)
    ids = {id(p) for p in base.parameters()}
    for k in (1, 2, 4):
        net = shared(base, activity_graph(k))
        assert {id(p) for p in net.parameters()} <= ids  # the very same tensors
        y, _ = net(torch.zeros(2, 3, net.dims))
        assert y.shape == (2, 3, 6 * (k + 1))


def test_activity_table_runs_on_a_tiny_config() -> None:
    from learners.srnn.activity import activity_config, run_activity

    config = {**activity_config(quick=True), "train": 12, "test": 6, "epochs": 1}
    out = run_activity(config)
    assert set(out["rows"]) == {"srnn_no_edges", "srnn", "srnn_multitask"}
    assert all(0.0 <= v <= 100.0 for row in out["rows"].values() for v in row)


def test_skeleton_poses_come_from_pybullets_humanoid() -> None:
    from learners.srnn.render import poses

    graph = motion_graph()
    [walk] = load_clips(graph, ["walk"])
    pts, bones = poses(walk.frames[:2], frame_layout(graph))
    assert pts.shape == (2, 15, 3) and len(bones) == 14
    assert not np.allclose(pts[0], pts[1])  # the pose moves between frames


def test_the_driver_srnn_trains_with_the_anticipation_learners_trainer() -> None:
    from learners.anticipation.data import load
    from learners.srnn.driver import SRNNAnticipator

    ds = load("all", 13)
    net = SRNNAnticipator("frnn_el", 13, 5, ds.inside, ds.outside, hidden=4, fusion=4,
                          epochs=1, eval_every=1, batch=64).fit(ds.X[:60], ds.y[:60])
    assert isinstance(net.net, SRNN) and sorted(net.checkpoints) == [1]
    probs = net.predict_steps(ds.X[60:70])
    assert probs.shape == (10, 7, 5) and np.allclose(probs.sum(-1), 1.0, atol=1e-5)
    with pytest.raises(STGraphError, match="inside features first"):
        SRNNAnticipator("frnn_el", 13, 5, ds.outside, ds.inside, hidden=4, fusion=4).fit(
            ds.X[:8], ds.y[:8])


def test_stopping_at_a_checkpoint_is_the_shorter_run_on_the_same_curriculum() -> None:
    from learners.srnn.train import build, fit

    graph = motion_graph()
    [walk] = load_clips(graph, ["walk"])
    sizes = {"lstm_hidden": 4}
    kept: dict[int, dict[str, torch.Tensor]] = {}
    torch.manual_seed(0)
    long = build("lstm3lr", graph, sizes, residual=True)
    fit(long, [walk.frames], iterations=6, batch=2, bptt=8, lr=1e-2, seed=1,
        checkpoints=[3, 6], on_checkpoint=lambda i: kept.update(
            {i: {k: v.clone() for k, v in long.state_dict().items()}}))
    assert sorted(kept) == [3, 6]
    torch.manual_seed(0)
    short = build("lstm3lr", graph, sizes, residual=True)
    # 3 iterations with the noise curriculum of the 6-iteration run: the checkpoint's weights
    fit(short, [walk.frames], iterations=3, batch=2, bptt=8, lr=1e-2, seed=1, schedule=6)
    for k, v in short.state_dict().items():
        assert torch.allclose(v, kept[3][k]), k
    with pytest.raises(ValueError, match="checkpoints within 1..3"):
        fit(short, [walk.frames], iterations=3, batch=2, bptt=8, lr=1e-2, seed=1,
            checkpoints=[4])


def test_validation_clips_come_from_the_training_clips_only() -> None:
    from learners.srnn.experiment import TEST_CLIPS, validation_split

    train = [n for n in clip_names() if n not in TEST_CLIPS]
    inner, val = validation_split(train, 3, seed=5)
    assert len(val) == 3 and sorted(inner + val) == sorted(train)
    assert not set(val) & set(TEST_CLIPS) and validation_split(train, 3, 5) == (inner, val)
    assert validation_split(train, 3, 6) != (inner, val)  # the seed draws them
    with pytest.raises(ValueError, match="val_clips must be in 1..10"):
        validation_split(train, 11, 0)


def test_nested_motion_run_selects_on_validation_and_tests_once() -> None:
    from learners.srnn.experiment import nested_config, run_motion_nested

    config = {**nested_config(quick=True, seed=2), "iterations": 4, "checkpoints": [2, 4],
              "noise_grid": [0.0, 1.0], "horizon": 25}
    out = run_motion_nested(config, models=("lstm3lr",))
    d, row = out["data"], out["rows"]["lstm3lr"]
    assert sorted(d["inner_train_clips"] + d["val_clips"]) == sorted(d["train_clips"])
    assert not set(d["val_clips"]) & set(d["test_clips"])
    # every (noise scale, checkpoint) is scored on the validation clips; the best one is kept
    assert [(p["noise_scale"], p["iterations"]) for p in row["grid"]] == \
        [(0.0, 2), (0.0, 4), (1.0, 2), (1.0, 4)]
    best = min(row["grid"], key=lambda p: p["val_score"])
    assert row["selected"] == {"noise_scale": best["noise_scale"],
                               "iterations": best["iterations"]}
    assert row["val_error"] == best["val_error"] and len(row["error"]) == 5
    assert out["rows"]["zero_velocity"]["error"] != out["rows"]["zero_velocity"]["val_error"]


def test_split_legs_graph_gives_each_leg_its_own_node_rnn(engine: Engine) -> None:
    graph = motion_graph(split_legs=True)
    _store(engine, graph)
    assert read_stgraph(engine.store, graph.name) == graph  # knowledge, not code
    assert frame_layout(graph) == frame_layout(motion_graph())  # the same frames
    torch.manual_seed(4)
    a = SRNN(graph, edge_fc=4, edge_hidden=4, node_hidden=4, node_fc=4)
    b = SRNN(graph, edge_fc=4, edge_hidden=4, node_hidden=4, node_fc=4)
    assert sorted(a.node_rnns) == ["arm", "left_leg", "right_leg", "spine"]
    h = hybrid(a, b, "left_leg")  # Fig. 5.9: only the left leg's nodeRNN is swapped
    for key, value in h.state_dict().items():
        want = (b if key.startswith("node_rnns.left_leg.") else a).state_dict()[key]
        assert torch.equal(value, want), key
