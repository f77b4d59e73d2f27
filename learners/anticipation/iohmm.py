"""IOHMM and AIO-HMM (dissertation section 4.8, appendix B): EM in numpy, per maneuver.

One model per maneuver explains the inside (driver) features ``z`` given the outside (road)
features ``x`` through discrete driver states ``h`` (eq. B.1; ``x`` itself is not modelled):

- transition ``P(h_t = j | h_{t-1} = i, x_t) = softmax_j(w_ij . [1, x_t])`` (log-linear);
- emission ``N(z_t | s_it mu_i, Sigma_i)`` with ``s_it = 1 + a_i . x_t`` (IOHMM) or
  ``s_it = 1 + a_i . x_t + b_i . z_{t-1}`` (AIO-HMM, the autoregressive output layer);
  ``Sigma_i`` full (``covariance="full"``, what appendix B's ``|S| |z|^3`` inference cost
  implies) or diagonal, its eigenvalues floored at ``min_var``.

EM (appendix B.1.1): the E-step is a vectorised forward-backward in log space over all
sequences at once; the M-step updates ``pi``, ``mu``, ``(a, b)`` and ``Sigma`` in closed form
(one block at a time, so every step raises the objective) and ``w`` by a few bounded-Hessian
(Boehning) Newton steps, which also never lower it. Small ridge terms keep the regressions
well posed; ``history`` records the penalised log-likelihood of every iteration.
"""

from __future__ import annotations

from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from scipy.special import logsumexp

__all__ = ["IOHMM", "IOHMMAnticipator", "forward_backward"]

_LOG2PI = float(np.log(2 * np.pi))


def forward_backward(log_pi: np.ndarray, log_a: np.ndarray, log_b: np.ndarray
                     ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Log-space forward-backward over N sequences of T steps and K states at once.

    ``log_pi`` (K,), ``log_a`` (N, T, K, K) with ``log_a[:, t]`` the transition into step t
    (``log_a[:, 0]`` unused), ``log_b`` (N, T, K) emission log-densities. Returns
    (``log_alpha`` (N, T, K), ``log_beta`` (N, T, K), prefix log-likelihoods (N, T)), where
    ``prefix[:, t] = log p(z_1..t | x_1..t)`` (what anticipation scores after each step).
    """
    n, t, k = log_b.shape
    alpha = np.empty((n, t, k))
    beta = np.zeros((n, t, k))
    alpha[:, 0] = log_pi + log_b[:, 0]
    for s in range(1, t):
        alpha[:, s] = logsumexp(alpha[:, s - 1, :, None] + log_a[:, s], axis=1) + log_b[:, s]
    for s in range(t - 2, -1, -1):
        beta[:, s] = logsumexp(log_a[:, s + 1] + (log_b[:, s + 1] + beta[:, s + 1])[:, None, :],
                               axis=2)
    return alpha, beta, logsumexp(alpha, axis=2)


def _bias(x: np.ndarray) -> np.ndarray:
    return np.concatenate([np.ones((*x.shape[:-1], 1)), x], axis=-1)


@dataclass
class IOHMM:
    """One maneuver's IOHMM (``autoregressive=False``) or AIO-HMM (``True``)."""

    states: int = 3
    autoregressive: bool = True
    iters: int = 40
    tol: float = 1e-5
    l2: float = 1e-2
    min_var: float = 1e-2
    newton_steps: int = 3
    seed: int = 0
    covariance: str = "diag"  # "diag" (K, Dz) or "full" (K, Dz, Dz): appendix B's Sigma_i
    log_pi: np.ndarray | None = None
    w: np.ndarray | None = None  # (K, K, 1 + Dx): row i = leaving state i
    mu: np.ndarray | None = None  # (K, Dz)
    coef: np.ndarray | None = None  # (K, Du): [a_i, b_i]
    var: np.ndarray | None = None  # (K, Dz) diagonal, or (K, Dz, Dz) full covariances
    history: list[float] = field(default_factory=list)

    # ---- the model -------------------------------------------------------------------
    def _u(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """The regressors of the emission scale: x_t, and z_{t-1} (zeros at t = 1) for AIO."""
        if not self.autoregressive:
            return x
        prev = np.concatenate([np.zeros_like(z[:, :1]), z[:, :-1]], axis=1)
        return np.concatenate([x, prev], axis=-1)

    def _terms(self, x: np.ndarray, z: np.ndarray
               ) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
        """(log_a (N,T,K,K), log_b (N,T,K), scale s (N,T,K), regressors u (N,T,Du))."""
        assert self.w is not None and self.mu is not None and self.var is not None
        xb = _bias(x)
        logits = np.einsum("ijd,ntd->ntij", self.w, xb)
        log_a = logits - logsumexp(logits, axis=3, keepdims=True)
        u = self._u(x, z)
        s = 1.0 + u @ np.asarray(self.coef).T
        diff = z[:, :, None, :] - s[..., None] * self.mu
        if self.covariance == "full":
            chol = np.linalg.cholesky(self.var)  # (K, Dz, Dz)
            sol = np.einsum("ntkd,ked->ntke", diff, np.linalg.inv(chol))  # L^-1 (z - mean)
            logdet = 2 * np.log(np.diagonal(chol, axis1=1, axis2=2)).sum(-1)
            log_b = -0.5 * ((sol ** 2).sum(-1) + logdet + diff.shape[-1] * _LOG2PI)
        else:
            log_b = -0.5 * ((diff ** 2 / self.var).sum(-1)
                            + (np.log(self.var) + _LOG2PI).sum(-1))
        return log_a, log_b, s, u

    def _precision(self) -> np.ndarray:
        """(K, Dz, Dz) inverse covariances (diagonal ones as matrices)."""
        assert self.var is not None
        if self.covariance == "full":
            return np.linalg.inv(self.var)
        return np.stack([np.diag(1.0 / v) for v in self.var])

    def _penalty(self) -> float:
        assert self.w is not None and self.coef is not None and self.log_pi is not None
        return (0.5 * self.l2 * (float((self.w ** 2).sum()) + float((self.coef ** 2).sum()))
                - 1e-3 * float(self.log_pi.sum()))

    def prefix_loglik(self, x: np.ndarray, z: np.ndarray) -> np.ndarray:
        """(N, T): log p(z_1..t | x_1..t) after every step t (one forward pass)."""
        log_a, log_b, _, _ = self._terms(np.asarray(x, float), np.asarray(z, float))
        assert self.log_pi is not None
        return forward_backward(self.log_pi, log_a, log_b)[2]

    # ---- EM ----------------------------------------------------------------------------
    def _init(self, x: np.ndarray, z: np.ndarray) -> None:
        rng = np.random.default_rng(self.seed)
        k, dz, du = self.states, z.shape[2], self._u(x, z).shape[2]
        flat = z.reshape(-1, dz)
        self.log_pi = np.full(k, -np.log(k))
        self.w = np.zeros((k, k, x.shape[2] + 1))
        self.mu = flat[rng.choice(flat.shape[0], size=k, replace=flat.shape[0] < k)].copy()
        self.coef = np.zeros((k, du))
        if self.covariance == "full":
            self.var = np.tile(_floor_eigen(np.cov(flat.T).reshape(dz, dz), self.min_var),
                               (k, 1, 1))
        else:
            self.var = np.tile(np.maximum(flat.var(0), self.min_var), (k, 1))

    def fit(self, x: np.ndarray, z: np.ndarray) -> IOHMM:
        """EM on N whole sequences: ``x`` (N, T, Dx) outside, ``z`` (N, T, Dz) inside."""
        x, z = np.asarray(x, float), np.asarray(z, float)
        if self.covariance not in ("diag", "full"):
            raise ValueError(f"IOHMM covariance must be 'diag' or 'full', got "
                             f"{self.covariance!r}")
        if x.ndim != 3 or z.ndim != 3 or x.shape[:2] != z.shape[:2] or x.shape[0] == 0:
            raise ValueError(f"IOHMM.fit needs x (N, T, Dx) and z (N, T, Dz) with the same N, "
                             f"T and N > 0; got {x.shape} and {z.shape}")
        self._init(x, z)
        self.history = []
        for _ in range(self.iters):
            log_a, log_b, s, u = self._terms(x, z)
            assert self.log_pi is not None
            alpha, beta, prefix = forward_backward(self.log_pi, log_a, log_b)
            ll = prefix[:, -1]
            self.history.append(float(ll.sum()) - self._penalty())
            if len(self.history) > 1 and \
                    self.history[-1] - self.history[-2] < self.tol * abs(self.history[-2]):
                break
            gamma = np.exp(alpha + beta - ll[:, None, None])  # (N, T, K)
            xi = np.exp(alpha[:, :-1, :, None] + log_a[:, 1:] + (log_b + beta)[:, 1:, None, :]
                        - ll[:, None, None, None])  # (N, T-1, K, K)
            self._m_step(x, z, u, gamma, xi)
        return self

    def _m_step(self, x: np.ndarray, z: np.ndarray, u: np.ndarray, gamma: np.ndarray,
                xi: np.ndarray) -> None:
        k, dz = self.states, z.shape[2]
        g0 = gamma[:, 0].sum(0) + 1e-3
        self.log_pi = np.log(g0 / g0.sum())
        g = gamma.reshape(-1, k)  # (M, K)
        zf, uf = z.reshape(-1, dz), u.reshape(-1, u.shape[2])
        # mu given the scale s (closed form; does not depend on sigma with a shared scale)
        s = 1.0 + uf @ np.asarray(self.coef).T  # (M, K)
        self.mu = ((g * s).T @ zf) / np.maximum((g * s * s).sum(0), 1e-12)[:, None]
        # (a, b) given mu and sigma: a ridge least squares per state
        pm = np.einsum("kde,ke->kd", self._precision(), self.mu)  # Sigma_i^-1 mu_i
        q = (self.mu * pm).sum(1)  # (K,)
        r = zf[:, None, :] - self.mu[None]  # (M, K, Dz)
        e = (r * pm[None]).sum(-1)  # (M, K)
        eye = np.eye(uf.shape[1])
        for i in range(k):
            lhs = q[i] * (uf * g[:, i:i + 1]).T @ uf + self.l2 * eye
            self.coef[i] = np.linalg.solve(lhs, uf.T @ (g[:, i] * e[:, i]))
        # sigma given mu and (a, b), floored (the constrained maximum)
        s = 1.0 + uf @ self.coef.T
        res = zf[:, None, :] - s[..., None] * self.mu[None]  # (M, K, Dz)
        mass = np.maximum(g.sum(0), 1e-12)
        if self.covariance == "full":
            scatter = np.einsum("mk,mkd,mke->kde", g, res, res) / mass[:, None, None]
            self.var = np.stack([_floor_eigen(c, self.min_var) for c in scatter])
        else:
            self.var = np.maximum((g[..., None] * res ** 2).sum(0) / mass[:, None],
                                  self.min_var)
        self._transition_step(_bias(x[:, 1:]).reshape(-1, x.shape[2] + 1),
                              xi.reshape(-1, k, k))

    def _transition_step(self, xb: np.ndarray, xi: np.ndarray) -> None:
        """Weighted multinomial logistic regression of each state's exits on [1, x_t].

        Newton steps with Boehning's bound 0.5 * sum v x x^T + l2 on the Hessian: every step
        raises the penalised Q (a monotone MM step), so EM stays monotone.
        """
        assert self.w is not None
        v = xi.sum(2)  # (M, K): expected visits of state i at t-1
        eye = np.eye(xb.shape[1])
        for i in range(self.states):
            bound = np.linalg.inv(0.5 * (xb * v[:, i:i + 1]).T @ xb + self.l2 * eye)
            for _ in range(self.newton_steps):
                logits = xb @ self.w[i].T  # (M, K)
                p = np.exp(logits - logsumexp(logits, axis=1, keepdims=True))
                grad = (xi[:, i] - v[:, i:i + 1] * p).T @ xb - self.l2 * self.w[i]
                self.w[i] = self.w[i] + grad @ bound

    # ---- generation (tests, documentation of the process) ------------------------------
    def sample(self, x: np.ndarray, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
        """(z (N, T, Dz), h (N, T)): inside features and states generated given inputs x."""
        assert self.w is not None and self.mu is not None and self.var is not None
        assert self.log_pi is not None and self.coef is not None
        n, t, _ = x.shape
        dz = self.mu.shape[1]
        z = np.zeros((n, t, dz))
        h = np.zeros((n, t), dtype=np.int64)
        pi = np.exp(self.log_pi)
        xb = _bias(x)
        for m in range(n):
            prev = np.zeros(dz)
            for s in range(t):
                if s == 0:
                    h[m, s] = rng.choice(self.states, p=pi / pi.sum())
                else:
                    logits = self.w[h[m, s - 1]] @ xb[m, s]
                    p = np.exp(logits - logsumexp(logits))
                    h[m, s] = rng.choice(self.states, p=p / p.sum())
                i = h[m, s]
                reg = np.concatenate([x[m, s], prev]) if self.autoregressive else x[m, s]
                scale = 1.0 + reg @ self.coef[i]
                noise = (np.linalg.cholesky(self.var[i]) @ rng.normal(size=dz)
                         if self.covariance == "full" else
                         rng.normal(size=dz) * np.sqrt(self.var[i]))
                z[m, s] = scale * self.mu[i] + noise
                prev = z[m, s]
        return z, h


def _floor_eigen(cov: np.ndarray, floor: float) -> np.ndarray:
    """The covariance nearest ``cov`` with every eigenvalue >= ``floor``: the constrained
    maximum of the Gaussian likelihood (so the M-step stays a maximisation)."""
    vals, vecs = np.linalg.eigh(0.5 * (cov + cov.T))
    return (vecs * np.maximum(vals, floor)) @ vecs.T


def _variant_key(states: int, road: bool, floor_index: int = 0) -> int:
    return 100 * floor_index + 10 * states + int(road)


@dataclass
class IOHMMAnticipator:
    """IOHMM / AIO-HMM behind the baselines' interface: one model per maneuver, Bayes' rule.

    ``fit`` trains every variant of the grid (emission variance floor x number of states x
    prior) and reports each through ``on_checkpoint(key, self)`` with key ``100 * j + 10 *
    states + road`` (``j`` indexes ``min_vars``), so the shared evaluation chooses the
    variant like an RNN's epoch: on validation events (nested) or on the test fold (the
    authors' protocol). Emissions have full covariances by default (appendix B's
    ``Sigma_i``; the ``|S| |z|^3`` of its complexity is their inversion), floored at
    ``min_var`` per eigenvalue: with a low floor the face features' states shrink onto a
    few frames and every step's likelihood ratio is overconfident, so the floor is chosen
    like the number of states. The prior is uniform (appendix B.1.2) or the
    road-context prior ``P(M | r_t)``: r_t says which binary outside features (lane on the
    left / right, near an intersection) were on in the observed prefix, counted over the
    training prefixes with add-one smoothing. It brings back the evidence of ``x`` about the
    maneuver that the conditional model ``p(z | x, M)`` leaves out (eq. B.1).
    """

    inside: Sequence[int]
    outside: Sequence[int]
    classes: int
    autoregressive: bool = True
    states: Sequence[int] = (2, 3, 4)
    priors: Sequence[bool] = (False, True)
    iters: int = 40
    seed: int = 0
    covariance: str = "full"
    min_vars: Sequence[float] = (0.01, 0.03, 0.1, 0.3)
    checkpoints: dict[int, list[IOHMM]] = field(default_factory=dict)
    active: int | None = None
    road_cols: tuple[int, ...] = ()
    road_table: np.ndarray | None = None  # (2 ** len(road_cols), C) log P(M | pattern)

    def fit(self, X: np.ndarray, y: np.ndarray,
            on_checkpoint: Callable[[int, Any], None] | None = None) -> IOHMMAnticipator:
        """Per-maneuver EM on the whole training events (short augmented copies dropped)."""
        full = (np.abs(X).sum(-1) > 0).all(1)
        if full.any():
            X, y = X[full], y[full]
        missing = [c for c in range(self.classes) if not (y == c).any()]
        if missing:
            raise ValueError(f"IOHMM: no training events of classes {missing}")
        if not all(1 <= k <= 9 for k in self.states) or not self.min_vars \
                or min(self.min_vars) <= 0:
            raise ValueError(f"IOHMM: states must be 1..9 (they are a digit of the variant "
                             f"key) and min_vars positive; got states {list(self.states)}, "
                             f"min_vars {list(self.min_vars)}")
        outside = list(self.outside)
        self.road_cols = tuple(c for c in outside if np.isin(X[..., c], (0.0, 1.0)).all())
        self.road_table = self._road_table(X, y)
        xs, zs = X[..., outside], X[..., list(self.inside)]
        for j, floor in enumerate(self.min_vars):
            for k in self.states:
                models = [IOHMM(k, self.autoregressive, iters=self.iters,
                                seed=self.seed * 1000 + 10 * k + c, min_var=float(floor),
                                covariance=self.covariance).fit(xs[y == c], zs[y == c])
                          for c in range(self.classes)]
                for road in self.priors:
                    key = _variant_key(k, road, j)
                    self.checkpoints[key] = models
                    self.active = key
                    if on_checkpoint is not None:
                        on_checkpoint(key, self)
        return self

    def describe(self, key: int) -> dict[str, Any]:
        """What variant ``key`` is: states, prior and emission variance floor."""
        j, k = divmod(key // 10, 10)
        return {"states": k, "prior": "road" if key % 10 else "uniform",
                "min_var": float(self.min_vars[j])}

    def _patterns(self, X: np.ndarray) -> np.ndarray:
        """(N, T) index of the road-feature pattern seen so far (OR over the prefix)."""
        if not self.road_cols:
            return np.zeros(X.shape[:2], dtype=np.int64)
        seen = np.maximum.accumulate(X[..., list(self.road_cols)] > 0.5, axis=1)
        return (seen * (2 ** np.arange(len(self.road_cols)))).sum(-1).astype(np.int64)

    def _road_table(self, X: np.ndarray, y: np.ndarray) -> np.ndarray:
        pat = self._patterns(X)
        counts = np.ones((2 ** len(self.road_cols), self.classes))
        np.add.at(counts, (pat.ravel(), np.repeat(y, X.shape[1])), 1.0)
        return np.log(counts / counts.sum(1, keepdims=True))

    def select(self, key: int) -> IOHMMAnticipator:
        """Use variant ``key`` (``100 * floor index + 10 * states + road``) of the grid."""
        if key not in self.checkpoints:
            raise ValueError(f"no IOHMM variant {key} (have {sorted(self.checkpoints)})")
        self.active = key
        return self

    def predict_steps(self, X: np.ndarray) -> np.ndarray:
        """(N, T, C): P(M | z_1..t, x_1..t) after each step (eq. B.7)."""
        if self.active is None:
            raise ValueError("IOHMMAnticipator.predict_steps before fit")
        models = self.checkpoints[self.active]
        xs, zs = X[..., list(self.outside)], X[..., list(self.inside)]
        ll = np.stack([m.prefix_loglik(xs, zs) for m in models], axis=-1)
        if self.active % 10 and self.road_table is not None:
            ll = ll + self.road_table[self._patterns(X)]
        ll -= ll.max(-1, keepdims=True)
        p = np.exp(ll)
        return (p / p.sum(-1, keepdims=True)).astype(np.float32)
