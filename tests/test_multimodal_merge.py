"""bench/multimodal_merge.py on a tiny configuration: the protocol (folds, thresholds from the
training folds only, the engine's own context score) and its scoring."""

from __future__ import annotations

import sys
from pathlib import Path

import pytest

sys.path.insert(0, str(Path(__file__).resolve().parent.parent / "bench"))

import multimodal_merge as mm  # noqa: E402

from engine.inference.builder import Thresholds  # noqa: E402


def test_prf_and_tune_on_crafted_pairs() -> None:
    assert mm.prf([True, True, False, False], [True, False, True, False]) == (0.5, 0.5, 0.5)
    assert mm.prf([False], [False]) == (1.0, 1.0, 1.0)  # nothing to find, nothing wrong
    # context misleads, the image cosine separates: tune leans on media and separates them
    train = [(0.0, 0.9, True), (0.1, 0.85, True), (1.0, 0.2, False), (0.9, 0.3, False)]
    w, t = mm.tune(train, mm.GRID_W)
    assert w > 0.5
    assert [(1 - w) * c + w * m >= t for c, m, _ in train] == [True, True, False, False]
    assert mm.tune(train, [0.0])[0] == 0.0


def test_tiny_run_scores_every_method_on_held_out_folds() -> None:
    mentions = mm.make_mentions(2, 32, seed=0)
    assert len(mentions) == 2 * sum(len(v) for v in mm.GROUPS.values())
    assert {m.model for m in mentions if m.name == "robot"} == {"panda", "kuka iiwa", "r2d2"}
    res = mm.evaluate(mentions, seed=0)
    # test pairs are pairs inside one fold: fewer than all same-name pairs
    all_pairs = mm.pairs_of(mentions, range(len(mentions)))
    assert 0 < res["pairs"] < len(all_pairs)
    methods = res["methods"]
    assert set(methods) == {"context", "context, tuned", "media", "context + media"}
    assert all(wt == (0.0, Thresholds().link) for wt in methods["context"]["w_t_per_fold"])
    assert all(w == 1.0 for w, _ in methods["media"]["w_t_per_fold"])
    for r in methods.values():
        assert 0.0 <= r["precision"] <= 1.0 and 0.0 <= r["recall"] <= 1.0
        assert len(r["w_t_per_fold"]) == mm.FOLDS


@pytest.mark.parametrize("name", sorted({m for ms in mm.GROUPS.values() for m in ms}))
def test_every_group_model_is_in_the_mapping(name: str) -> None:
    assert name in {e.name for e in mm.load_mapping()}
