"""Streaming anticipation latency: one 0.8 s step with the LSTM state kept vs recomputing
the whole window at every step (section 4.9.5 quotes 0.2 ms per anticipation on a K40 GPU).

Trains F-RNN-EL at section 4.9.2's sizes for a few epochs (latency does not depend on the
weights), checks that streaming equals the batch prediction on every event, then times both
ways over all events, one event at a time as a car would see them.

    .venv/bin/python bench/anticipation_stream.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

import numpy as np

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

from learners.anticipation.data import augment, load  # noqa: E402


def main() -> int:
    import torch

    from learners.anticipation.models import RNNAnticipator, StreamState, n_parameters

    torch.set_num_threads(1)
    ds = load("all", 13)
    net = RNNAnticipator("frnn_el", 13, len(ds.classes), ds.inside, ds.outside, epochs=3,
                         eval_every=3).fit(*augment(ds.X, ds.y, copies=1))
    batch = net.predict_steps(ds.X)
    stream_s, window_s, worst = [], [], 0.0
    for i in range(ds.y.size):
        st = StreamState()
        for t in range(ds.steps):
            t0 = time.perf_counter()
            p = net.step(ds.X[i, t], st)
            stream_s.append(time.perf_counter() - t0)
            t0 = time.perf_counter()
            q = net.predict_steps(ds.X[i:i + 1, :t + 1])[0, -1]
            window_s.append(time.perf_counter() - t0)
            worst = max(worst, float(np.abs(p - batch[i, t]).max()),
                        float(np.abs(q - batch[i, t]).max()))
    s, w = np.array(stream_s) * 1e3, np.array(window_s) * 1e3
    print(f"F-RNN-EL ({n_parameters(net.net)} parameters), {ds.y.size} events x {ds.steps} "
          f"steps, CPU 1 thread")
    print(f"streaming step:      median {np.median(s):.3f} ms, p95 {np.percentile(s, 95):.3f} ms")
    print(f"window recomputed:   median {np.median(w):.3f} ms, p95 {np.percentile(w, 95):.3f} ms")
    print(f"max |streaming - batch| probability difference: {worst:.2e}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
