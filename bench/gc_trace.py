"""The cyclic collector's passes in the process that imports it, written as JSON to
``$ROBOBRAIN_BENCH_GC_OUT`` (every second and at exit): ``[start, seconds, generation]`` per
pass, ``start`` on ``time.perf_counter()`` (the same clock in every process on Linux).

Why: a collection stops every thread of the process, the event loop included, for as long
as it walks the live objects; bench/hostile_bench.py imports this into the server it starts
to show how long the server's own collections held everyone during each run.
"""

from __future__ import annotations

import atexit
import gc
import json
import os
import threading
import time
from typing import Any

OUT = os.environ.get("ROBOBRAIN_BENCH_GC_OUT")
EVENTS: list[tuple[float, float, int]] = []
_started = [0.0]


def _callback(phase: str, info: dict[str, Any]) -> None:
    if phase == "start":
        _started[0] = time.perf_counter()
    else:
        EVENTS.append((_started[0], time.perf_counter() - _started[0], info["generation"]))


def _dump() -> None:
    if OUT:
        with open(OUT + ".tmp", "w") as f:
            json.dump(list(EVENTS), f)
        os.replace(OUT + ".tmp", OUT)


def _every_second() -> None:
    while True:
        time.sleep(1.0)
        _dump()


if OUT:
    gc.callbacks.append(_callback)
    atexit.register(_dump)
    threading.Thread(target=_every_second, name="gc-trace", daemon=True).start()
