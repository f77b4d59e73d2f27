"""How long the hostile programs of issue 16 (section 1) run, in-process, against a budget.

Each program runs once on a hub with SPOKES spokes (the neighbourhood-per-element program of
the issue), or on an empty store (doubling, nested calls); the line says how long it took
and how it ended (a truncated answer, or the limit error and the bound it names). Before the
budget of rql/budget.py these ran 2 to 14 s against 0.2 s; now each stops near the budget.

    .venv/bin/python bench/rql_bounds.py [--budget 0.2] [--spokes 2000]
"""

from __future__ import annotations

import argparse
import time

import rql
from engine.memory import MemoryStore
from engine.model import Edge, Node

HUB_MAP = "map (\\x -> fetch (x) <- (h) -> (y)) (fetch ({handle: 'hub'}) -> (s))"


def doubling(kind: str, times: int) -> str:
    seed = "'abcdefgh'" if kind == "string" else "[1, 2, 3, 4, 5, 6, 7, 8]"
    lines = [f"d0 := {seed}"] + [f"d{i} := d{i - 1} + d{i - 1}" for i in range(1, times + 1)]
    return "\n".join(lines + [f"length d{times}"])


PROGRAMS = {
    "hub map": HUB_MAP,
    "take 400 of hub map": f"take 400 ({HUB_MAP})",
    "string doubling x26": doubling("string", 26),
    "list doubling x23": doubling("list", 23),
    "nested calls 2^22": "t f x := f (f x)\n" + "t (" * 22 + "\\y -> y + 1" + ")" * 22 + " 0",
    "ys == ys (N x N keys)": "xs := fetch ({handle: 'hub'}) -> (s)\nys := map (\\x -> xs) xs\n"
                             "ys == ys",
}


def hub_store(spokes: int) -> MemoryStore:
    s = MemoryStore()
    s.put_nodes([Node("hub", "hub")] + [Node(f"s{i}", f"spoke {i}") for i in range(spokes)])
    s.put_edges(Edge("hub", "HasPart", f"s{i}", 0.5) for i in range(spokes))
    return s


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--budget", type=float, default=0.2, help="rql_time_budget_s")
    ap.add_argument("--spokes", type=int, default=2000)
    args = ap.parse_args()
    store = hub_store(args.spokes)
    print(f"time budget {args.budget:g} s, hub with {args.spokes} spokes")
    print(f"{'program':24s} {'seconds':>8s}  outcome")
    for name, program in PROGRAMS.items():
        t0 = time.perf_counter()
        try:
            a = rql.execute(store, program, limits={"time_budget_s": args.budget})
            out = f"answer, truncated: {a['reason']}" if a["truncated"] else "answer"
        except rql.RQLError as e:
            out = f"{e.kind} error: {e.message}"
        print(f"{name:24s} {time.perf_counter() - t0:8.3f}  {out[:110]}")


if __name__ == "__main__":
    main()
