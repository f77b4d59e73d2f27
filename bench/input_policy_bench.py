"""What the input policy costs at ingest: the policy check of WordNet feeds next to their
pydantic validation (the baseline), measured in the same run.

    .venv/bin/python bench/input_policy_bench.py [--feeds 10]

Prints seconds for each and the policy's share; the feeds are WordNet 3.0's (Debian
``wordnet-base``), 2,000 synsets each, as ``robobrain ingest wordnet`` submits them.
"""

from __future__ import annotations

import argparse
import itertools
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from engine import input_policy  # noqa: E402
from ingest import wordnet  # noqa: E402
from ingest.parser import validate  # noqa: E402


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--feeds", type=int, default=10, help="WordNet feeds to check")
    args = parser.parse_args()
    feeds = list(itertools.islice(wordnet.wordnet_feeds(), args.feeds))
    nodes = sum(len(f["nodes"]) for f in feeds)
    t0 = time.perf_counter()
    for feed in feeds:
        validate(feed, checked=True)  # pydantic only
    t1 = time.perf_counter()
    for feed in feeds:
        assert not input_policy.json_issues(feed)
    t2 = time.perf_counter()
    base, cost = t1 - t0, t2 - t1
    print(f"{len(feeds)} WordNet feeds, {nodes:,} node specs")
    print(f"  pydantic validation (baseline): {base:7.3f} s")
    print(f"  input policy check:             {cost:7.3f} s  ({cost / base:.0%} of the baseline)")


if __name__ == "__main__":
    main()
