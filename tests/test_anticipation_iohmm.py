"""IOHMM / AIO-HMM (appendix B): the forward-backward, EM, and maneuver recovery.

Synthetic sequences come from known models whose maneuvers share the same emissions and
differ only in how the outside input drives the driver's state (and, for AIO-HMM, in the
autoregressive term), so a model that ignored the inputs could not tell them apart.
"""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from learners.anticipation.data import augment, load
from learners.anticipation.experiment import run_cv
from learners.anticipation.iohmm import IOHMM, IOHMMAnticipator, forward_backward


def _known(autoregressive: bool, flip: bool) -> IOHMM:
    """Two states with emissions (2, 0) / (0, 2); input x_1 = 1 sends the chain to state
    1 (or to state 0 when ``flip``)."""
    m = IOHMM(2, autoregressive)
    m.log_pi = np.log(np.array([0.5, 0.5]))
    sign = -1.0 if flip else 1.0
    m.w = np.zeros((2, 2, 3))
    m.w[:, 1, 0] = -2.0 * sign  # bias against state 1 ...
    m.w[:, 1, 1] = 4.0 * sign   # ... unless x_1 is on
    m.mu = np.array([[2.0, 0.0], [0.0, 2.0]])
    du = 4 if autoregressive else 2
    m.coef = np.zeros((2, du))
    if autoregressive:
        m.coef[:, 2:] = 0.15 * sign  # z_{t-1} scales the mean
    m.var = np.full((2, 2), 0.5)
    return m


def _inputs(n: int, t: int, rng: np.random.Generator) -> np.ndarray:
    return rng.integers(0, 2, size=(n, t, 2)).astype(float)


def test_forward_backward_equals_enumerating_every_state_path() -> None:
    rng = np.random.default_rng(1)
    m = _known(True, False)
    m.w = rng.normal(size=m.w.shape)
    m.coef = 0.2 * rng.normal(size=m.coef.shape)
    x, z = _inputs(3, 4, rng), rng.normal(size=(3, 4, 2))
    log_a, log_b, _, _ = m._terms(x, z)
    alpha, beta, prefix = forward_backward(m.log_pi, log_a, log_b)
    for n in range(3):
        for t in range(1, 5):
            paths = [m.log_pi[p[0]] + log_b[n, 0, p[0]]
                     + sum(log_a[n, s, p[s - 1], p[s]] + log_b[n, s, p[s]] for s in range(1, t))
                     for p in itertools.product(range(2), repeat=t)]
            assert prefix[n, t - 1] == pytest.approx(np.logaddexp.reduce(paths), abs=1e-9)
    # posteriors of each step sum to one
    gamma = np.exp(alpha + beta - prefix[:, -1:, None])
    np.testing.assert_allclose(gamma.sum(-1), 1.0, atol=1e-9)


@pytest.mark.parametrize("autoregressive", [False, True], ids=["iohmm", "aio_hmm"])
def test_em_recovers_which_maneuver_produced_a_sequence(autoregressive: bool) -> None:
    rng = np.random.default_rng(0)
    truth = [_known(autoregressive, False), _known(autoregressive, True)]
    train, test = [], []
    for m in truth:
        x = _inputs(100, 6, rng)
        train.append((x, m.sample(x, rng)[0]))
        xt = _inputs(60, 6, rng)
        test.append((xt, m.sample(xt, rng)[0]))
    fitted = [IOHMM(2, autoregressive, iters=30, seed=3).fit(x, z) for x, z in train]
    for m in fitted:  # EM never lowers its (penalised) log-likelihood
        assert np.diff(m.history).min() > -1e-6 * abs(m.history[0])
        assert m.history[-1] > m.history[0]
    # the known emissions come back (up to the order of the states)
    order = np.argsort(fitted[0].mu[:, 0])  # state "1" (emits (0, 2)) first
    np.testing.assert_allclose(fitted[0].mu[order], [[0.0, 2.0], [2.0, 0.0]], atol=0.35)
    # and how x_1 drives the chain: +4 on the logit of entering state "1"
    w = fitted[0].w
    effect = w[:, order[0], 1] - w[:, order[1], 1]
    np.testing.assert_allclose(effect, 4.0, atol=1.0)

    def accuracy(models: list[IOHMM]) -> float:
        hits = 0
        for label, (x, z) in enumerate(test):
            ll = np.stack([m.prefix_loglik(x, z)[:, -1] for m in models], axis=1)
            hits += int((ll.argmax(1) == label).sum())
        return hits / 120

    best = accuracy(truth)
    assert best > 0.9
    assert accuracy(fitted) >= best - 0.05


def test_bad_training_input_is_refused_with_the_shapes() -> None:
    with pytest.raises(ValueError, match=r"x \(N, T, Dx\) and z \(N, T, Dz\).*\(3, 4, 2\)"):
        IOHMM(2).fit(np.zeros((3, 4, 2)), np.zeros((3, 5, 2)))
    with pytest.raises(ValueError, match=r"covariance must be 'diag' or 'full', got 'tied'"):
        IOHMM(2, covariance="tied").fit(np.zeros((3, 4, 2)), np.zeros((3, 4, 2)))
    X = np.ones((6, 7, 13), dtype=np.float32)
    with pytest.raises(ValueError, match=r"no training events of classes \[2\]"):
        IOHMMAnticipator(range(9), range(9, 13), 3).fit(X, np.array([0, 1] * 3))
    with pytest.raises(ValueError, match=r"states must be 1..9.*\[10\]"):
        IOHMMAnticipator(range(9), range(9, 13), 2, states=(10,)).fit(X, np.array([0, 1] * 3))
    with pytest.raises(ValueError, match=r"min_vars positive.*\[0.0\]"):
        IOHMMAnticipator(range(9), range(9, 13), 2, min_vars=(0.0,)).fit(X,
                                                                        np.array([0, 1] * 3))


def test_aio_hmm_on_brain4cars_through_the_shared_evaluation() -> None:
    ds = load("all", 13)
    idx = np.concatenate([np.flatnonzero(ds.y == c)[:15] for c in range(5)])
    Xa, ya = augment(ds.X[idx], ds.y[idx], copies=1, seed=0)
    seen: list[int] = []
    model = IOHMMAnticipator(ds.inside, ds.outside, 5, states=(2,), iters=5,
                             min_vars=(0.01, 0.1))
    model.fit(Xa, ya, on_checkpoint=lambda key, m: seen.append(key))
    # two states, uniform then road-context prior, for each variance floor
    assert seen == [20, 21, 120, 121]
    assert model.describe(121) == {"states": 2, "prior": "road", "min_var": 0.1}
    for key, floor in ((20, 0.01), (120, 0.1)):  # every covariance respects its floor
        for m in model.checkpoints[key]:
            assert m.covariance == "full" and m.min_var == floor
            assert np.linalg.eigvalsh(m.var).min() >= floor * (1 - 1e-9)
    assert model.road_cols == (9, 10, 11)  # the binary road features; speed is not
    for key in seen:
        p = model.select(key).predict_steps(ds.X[idx])
        assert p.shape == (idx.size, 7, 5) and np.allclose(p.sum(-1), 1.0, atol=1e-5)
    r = run_cv(ds, "aio_hmm", {"folds": 2, "copies": 1, "iohmm_states": (2,),
                               "iohmm_iters": 5, "iohmm_min_vars": (0.1,)}, seed=0)
    assert len(r.nested) == 2 and {row["epoch"] for row in r.nested} <= {20, 21}


def test_full_covariance_tells_apart_maneuvers_that_differ_only_in_correlation() -> None:
    """Appendix B's Sigma_i is a full covariance (its inference costs |S| |z|^3): driver
    features whose columns move together (an L2-normalised histogram) carry evidence in
    their correlation that a diagonal model cannot see."""
    rng = np.random.default_rng(0)

    def events(rho: float, n: int) -> tuple[np.ndarray, np.ndarray]:
        cov = np.array([[1.0, rho], [rho, 1.0]])
        z = rng.multivariate_normal([0.0, 0.0], cov, size=(n, 5))
        return np.zeros((n, 5, 1)), z

    train = [events(0.8, 80), events(-0.8, 80)]
    test = [events(0.8, 50), events(-0.8, 50)]

    def accuracy(covariance: str) -> float:
        models = [IOHMM(1, False, iters=10, covariance=covariance).fit(x, z) for x, z in train]
        for m in models:  # EM is monotone with full covariances too
            assert np.diff(m.history).min() > -1e-6 * abs(m.history[0])
        hits = 0
        for label, (x, z) in enumerate(test):
            ll = np.stack([m.prefix_loglik(x, z)[:, -1] for m in models], axis=1)
            hits += int((ll.argmax(1) == label).sum())
        return hits / 100

    assert accuracy("full") > 0.95
    assert accuracy("diag") < 0.7


def test_the_variance_floor_bounds_every_eigenvalue_and_keeps_the_rest() -> None:
    from learners.anticipation.iohmm import _floor_eigen

    rng = np.random.default_rng(2)
    a = rng.normal(size=(4, 4))
    cov = a @ np.diag([3.0, 1.0, 1e-3, 1e-5]) @ a.T
    floored = _floor_eigen(cov, 0.1)
    vals, vecs = np.linalg.eigh(cov)
    np.testing.assert_allclose(np.linalg.eigvalsh(floored), np.sort(np.maximum(vals, 0.1)),
                               rtol=1e-9)
    # same eigenvectors: the floor changes only the eigenvalues below it
    np.testing.assert_allclose(vecs.T @ floored @ vecs, np.diag(np.maximum(vals, 0.1)),
                               atol=1e-9)
