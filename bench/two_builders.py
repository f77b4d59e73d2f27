"""Issue 16's two-builder scenario, scaled down: two ``robobrain worker`` started at once on one
data dir holding 300 feeds, 60 approvals and 20 add / delete edit pairs. Prints what a second
builder does: exit codes, documents whose operations were logged twice, approvals in the graph
a server would load, and whether ``robobrain rebuild`` succeeds and equals it.

    .venv/bin/python bench/two_builders.py [--tree DIR] [--runs 3]

``--tree`` runs the workers from another checkout (to compare with an older commit:
``git archive 5008664 | tar -x -C /tmp/old``, then ``--tree /tmp/old``); the scenario is built
with this checkout's KB, whose schema an older one reads too.
"""

from __future__ import annotations

import argparse
import os
import subprocess
import sys
import tempfile
from collections import Counter
from itertools import pairwise
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent
sys.path.insert(0, str(ROOT))

N_FEEDS, WIDTH, N_APPROVALS, N_EDIT_PAIRS = 300, 12, 60, 20


def scenario() -> list[tuple]:
    docs: list[tuple] = []
    for i in range(N_FEEDS):
        handles = [f"c{i * 10 + k}" for k in range(WIDTH)]
        feed = {"source": f"src{i % 7}", "source_version": "1",
                "nodes": [{"handle": h, "name": f"concept {h[1:]}", "type": "Concept"}
                          for h in handles],
                "edges": [{"src": a, "type": "IsTypeOf", "dst": b} for a, b in pairwise(handles)]}
        docs.append(("feed", feed, f"src{i % 7}", None, None))
    docs += [("feedback", {"target": {"handle": f"c{i * 10}"}, "verdict": "approve",
                           "user": "u", "nonce": str(i)}, "user:u", None, None)
             for i in range(N_APPROVALS)]
    for i in range(N_EDIT_PAIRS):
        node = {"handle": f"w_tmp{i}", "name": f"temp {i}", "type": "Concept"}
        docs.append(("edit", {"op": "add_node", "node": node, "user": "u", "nonce": str(i)},
                     "user:u", None, None))
        docs.append(("edit", {"op": "delete_node", "node": {"handle": f"w_tmp{i}"},
                              "user": "u", "nonce": str(i)}, "user:u", None, None))
    return docs


def robobrain(tree: Path, data: Path, *args: str) -> subprocess.Popen:
    env = {**os.environ, "PYTHONPATH": str(tree), "ROBOBRAIN_STARTER_KNOWLEDGE": "none",
           "ROBOBRAIN_SNAPSHOT_EVERY_OPS": "300"}
    return subprocess.Popen([sys.executable, "-c", "from api.cli import app; "
                             "app(prog_name='robobrain')", "--data-dir", str(data), *args],
                            cwd=tree, env=env, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)


def one_run(tree: Path) -> str:
    import sqlite3

    from engine.kb import KB

    data = Path(tempfile.mkdtemp(prefix="two-builders-")) / "data"
    kb = KB(data / "kb.sqlite")
    kb.submit_many(scenario())
    kb.close()
    workers = [robobrain(tree, data, "worker") for _ in range(2)]
    codes = [w.wait(600) for w in workers]
    crashed = sum("Traceback" in w.stderr.read() for w in workers)
    db = sqlite3.connect(data / "kb.sqlite")
    twice = sum(1 for n in Counter(d for (d,) in db.execute("SELECT doc_id FROM ops")).values()
                if n > 1)
    status = dict(db.execute("SELECT status, COUNT(*) FROM status GROUP BY status").fetchall())
    db.close()
    code = ("from engine.runtime import Engine; from engine.settings import Settings; "
            "from engine.store import graph_signature; import hashlib; "
            f"e = Engine(Settings(data_dir={str(data)!r}, starter_knowledge='none')); "
            "print(sum(n.approvals for n in e.store.iter_nodes()), "
            "hashlib.sha256(repr(graph_signature(e.store)).encode()).hexdigest()[:16])")

    def loaded() -> tuple[str, str]:
        out = subprocess.run([sys.executable, "-c", code], cwd=tree, capture_output=True,
                             text=True, env={**os.environ, "PYTHONPATH": str(tree)})
        parts = out.stdout.split()
        return (parts[0], parts[1]) if len(parts) == 2 else ("?", "?")

    approvals, live = loaded()
    rebuilt = robobrain(tree, data, "rebuild")
    rebuilt.communicate(timeout=600)
    _, after = loaded()
    return (f"exit codes {codes}, crashed {crashed}, statuses {status}, documents logged twice "
            f"{twice}, approvals in the loaded graph {approvals}/{N_APPROVALS}, rebuild exit "
            f"{rebuilt.returncode}, rebuilt == loaded: {after == live}")


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--tree", type=Path, default=ROOT, help="checkout the workers run from")
    parser.add_argument("--runs", type=int, default=3)
    args = parser.parse_args()
    print(f"workers from {args.tree}: {N_FEEDS} feeds, {N_APPROVALS} approvals, "
          f"{N_EDIT_PAIRS} add/delete pairs, two workers at once")
    for i in range(args.runs):
        print(f"  run {i + 1}: {one_run(args.tree.resolve())}")


if __name__ == "__main__":
    main()
