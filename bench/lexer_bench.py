"""Benchmark: lark's LALR parse of the paper's RQL examples with RQL's own lexer
(rql/lexer.py, lark's public ``lexer=`` hook) against lark's basic lexer, same grammar, same
post-lexer and transformer, in one run (p50 of 2,000 parses, best of 5 rounds, µs).

    .venv/bin/python bench/lexer_bench.py
"""

from __future__ import annotations

import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parent.parent))

from lark import Lark  # noqa: E402

from rql.lexer import PostLex  # noqa: E402
from rql.parser import GRAMMAR_PATH, _lark, _ToAST  # noqa: E402

EXAMPLES = {
    "6.6.1": "fetch(({name: 'Human'}) -> ['CanUse'] -> (v))",
    "6.7.1": "attributes n := fetch({name: n}) -> ['HasAttribute'] -> (v)\n"
             "trajectories a := fetch({handle: a}) -> ['HasTrajectory'] -> (v)\n"
             "trajectory_parameters := map(λa → trajectories a) attributes 'egg'",
}


def p50_us(parser: Lark, text: str, rounds: int = 5, n: int = 2000) -> float:
    best = []
    for _ in range(rounds):
        ts = []
        for _ in range(n):
            t0 = time.perf_counter_ns()
            parser.parse(text)
            ts.append(time.perf_counter_ns() - t0)
        ts.sort()
        best.append(ts[len(ts) // 2] / 1000)
    return min(best)


def main() -> None:
    ours = _lark()
    basic = Lark(GRAMMAR_PATH.read_text(encoding="utf-8"), parser="lalr", lexer="basic",
                 maybe_placeholders=True, postlex=PostLex(), transformer=_ToAST(), cache=True)
    for name, text in EXAMPLES.items():
        a, b = p50_us(basic, text), p50_us(ours, text)
        print(f"{name}: lark basic lexer {a:6.1f} us | RQLLexer {b:6.1f} us | {1 - b / a:.0%} less")


if __name__ == "__main__":
    main()
