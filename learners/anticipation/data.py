"""Brain4Cars features: loading, stratified folds, the authors' augmentation, class balance.

The released features are 7 steps of 0.8 s before each maneuver (README of the data). Folds
are stratified over all events with a fixed seed, never the authors' single released split.
Augmentation follows the authors' anticipation code: each training event also appears as
random contiguous runs of at least ``min_len`` steps with the first step kept before them,
left zero-padded to the full length, so the model sees short (early) contexts; balancing
replicates those samples so every maneuver contributes the same number of sequences.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["AUGMENT_SCHEMES", "DATA_FILES", "STEP_S", "STRAIGHT", "Dataset", "DataError", "augment",
           "data_dir", "load", "stratified_folds", "validation_split"]

STEP_S = 0.8
"""Seconds between two feature steps (20 video frames)."""
STRAIGHT = "end_action"
"""The label of driving straight (no maneuver) in the released files."""

DATA_FILES = {
    ("all", 13): "brain4cars_all.npz",
    ("all", 16): "brain4cars_all_new_features.npz",
    ("lane", 13): "brain4cars_lane.npz",
    ("turns", 13): "brain4cars_turns.npz",
}
# inside (driver) and outside (road) stream columns, dissertation section 4.7 / data README
_STREAMS = {13: (tuple(range(0, 9)), tuple(range(9, 13))),
            16: (tuple(range(0, 12)), tuple(range(12, 16)))}


class DataError(ValueError):
    """The Brain4Cars files are missing or not what the loader expects."""


@dataclass(frozen=True)
class Dataset:
    """Events of one setting: ``X`` (N, T, D) float32, ``y`` (N,) class indices.

    ``classes[0]`` is always driving straight, so index 0 means "no maneuver".
    """

    name: str
    X: np.ndarray
    y: np.ndarray
    classes: tuple[str, ...]
    inside: tuple[int, ...]
    outside: tuple[int, ...]
    path: str

    @property
    def steps(self) -> int:
        return int(self.X.shape[1])

    def counts(self) -> dict[str, int]:
        return {str(c): int((self.y == i).sum()) for i, c in enumerate(self.classes)}


def data_dir(repo_root: Path | None = None) -> Path:
    """``../shared/data/brain4cars`` beside the repository (where CI puts its copy)."""
    root = repo_root or Path(__file__).resolve().parents[2]
    return (root.parent / "shared" / "data" / "brain4cars").resolve()


def load(setting: str = "all", dims: int = 13, directory: Path | None = None) -> Dataset:
    """The events of ``setting`` (all / lane / turns) with 13- or 16-dim features."""
    if (setting, dims) not in DATA_FILES:
        known = ", ".join(f"{s}/{d}" for s, d in DATA_FILES)
        raise DataError(f"no Brain4Cars file for setting {setting!r} with {dims}-dim features "
                        f"(known: {known})")
    directory = directory or data_dir()
    path = directory / DATA_FILES[(setting, dims)]
    if not path.is_file():
        raise DataError(f"Brain4Cars features not found at {path}: put the released npz files "
                        "(see shared/data/brain4cars/README.md) in ../shared/data/brain4cars "
                        "beside the repository")
    with np.load(path, allow_pickle=False) as z:
        missing = {"features", "maneuver"} - set(z.files)
        if missing:
            raise DataError(f"{path}: arrays {sorted(missing)} missing (has {z.files})")
        X = np.asarray(z["features"], dtype=np.float32)
        names = np.asarray(z["maneuver"]).astype(str)
    if X.ndim != 3 or X.shape[2] != dims or X.shape[0] != names.shape[0]:
        raise DataError(f"{path}: features have shape {X.shape}, expected (N, T, {dims}) with "
                        f"N = {names.shape[0]} maneuver labels")
    if not np.isfinite(X).all():
        raise DataError(f"{path}: features contain NaN or infinite values")
    others = sorted(set(names) - {STRAIGHT})
    if STRAIGHT not in set(names):
        raise DataError(f"{path}: no '{STRAIGHT}' (driving straight) events")
    classes = (STRAIGHT, *(str(o) for o in others))
    y = np.array([classes.index(n) for n in names], dtype=np.int64)
    inside, outside = _STREAMS[dims]
    return Dataset(f"{setting}-{dims}", X, y, classes, inside, outside, str(path))


def stratified_folds(y: np.ndarray, k: int = 5, seed: int = 0) -> list[np.ndarray]:
    """``k`` test-index arrays, each with about the same share of every class."""
    if k < 2:
        raise DataError(f"need at least 2 folds, got {k}")
    rng = np.random.default_rng(seed)
    folds: list[list[int]] = [[] for _ in range(k)]
    for c in np.unique(y):
        idx = rng.permutation(np.flatnonzero(y == c))
        if idx.size < k:
            raise DataError(f"class {int(c)} has {idx.size} events, fewer than {k} folds")
        offset = int(rng.integers(k))
        for j, i in enumerate(idx):
            folds[(j + offset) % k].append(int(i))
    return [np.sort(np.array(f, dtype=np.int64)) for f in folds]


def validation_split(idx: np.ndarray, y: np.ndarray, share: float = 0.2,
                     seed: int = 0) -> tuple[np.ndarray, np.ndarray]:
    """(train, validation) of the training indices ``idx``, stratified: the nested part."""
    rng = np.random.default_rng(seed)
    val: list[int] = []
    for c in np.unique(y[idx]):
        members = rng.permutation(idx[y[idx] == c])
        val.extend(members[:max(1, round(share * members.size))].tolist())
    val_arr = np.sort(np.array(val, dtype=np.int64))
    return np.setdiff1d(idx, val_arr), val_arr


AUGMENT_SCHEMES = ("window", "subset")


def augment(X: np.ndarray, y: np.ndarray, *, copies: int = 10, min_len: int = 4,
            balance: bool = True, seed: int = 0, scheme: str = "subset"
            ) -> tuple[np.ndarray, np.ndarray]:
    """Training sequences: each event as itself plus random sub-sequences, class-balanced.

    ``window`` is the authors' (``createData`` of their anticipation code, NeuralModels'
    ``sampleSubSequences`` with ``copy_start_state``): a contiguous run of ``l`` steps,
    ``min_len <= l <= T``, from a random start, with step 0 put before it when the run
    starts later, so short *early* contexts end where the loss weighs most. ``subset`` (the
    first version's reading) keeps step 0 and an ordered random subset of the later steps,
    ``min_len`` steps at least. Either is placed at the end of the window with zeros
    before it. With ``balance`` every class gets as many sequences as the largest one.
    """
    n, t, _ = X.shape
    if not 1 <= min_len <= t:
        raise DataError(f"min_len must be in 1..{t}, got {min_len}")
    if scheme not in AUGMENT_SCHEMES:
        raise DataError(f"unknown augmentation scheme {scheme!r}; one of "
                        f"{', '.join(AUGMENT_SCHEMES)}")
    rng = np.random.default_rng(seed)
    counts = np.bincount(y)
    target = int(counts.max()) * (copies + 1)
    out_x: list[np.ndarray] = []
    out_y: list[int] = []
    for c in np.unique(y):
        members = np.flatnonzero(y == c)
        need = target if balance else members.size * (copies + 1)
        for j in range(need):
            i = int(members[j % members.size])
            if j < members.size:
                out_x.append(X[i])  # every event once as it is
            else:
                steps = _window(rng, t, min_len) if scheme == "window" else \
                    _subset(rng, t, min_len)
                seq = np.zeros_like(X[i])
                seq[t - steps.size:] = X[i][steps]
                out_x.append(seq)
            out_y.append(int(c))
    order = rng.permutation(len(out_y))
    return np.stack(out_x)[order], np.array(out_y, dtype=np.int64)[order]


def _window(rng: np.random.Generator, t: int, min_len: int) -> np.ndarray:
    """Step 0, then a contiguous run [start, start + l) (just the run when it starts at 0)."""
    length = int(rng.integers(min_len, t + 1))
    start = int(rng.integers(0, t - length + 1))
    run = np.arange(start, start + length)
    return run if start == 0 else np.concatenate(([0], run))


def _subset(rng: np.random.Generator, t: int, min_len: int) -> np.ndarray:
    """Step 0 and an ordered random subset of the later steps, ``min_len`` steps in all."""
    length = int(rng.integers(min_len, t + 1))
    later = np.sort(rng.choice(np.arange(1, t), size=length - 1, replace=False))
    return np.concatenate(([0], later))
