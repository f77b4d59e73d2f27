"""Mutation testing of the core: one mutmut 3 run per module, each with only its fast tests.

Why per module: the machine is small and shared, and a mutant is only worth the tests that
can see it. Each module runs in its own scratch copy of the working tree (so a run never
touches the files other people are editing, and never leaves a mutant behind), with a
``[tool.mutmut]`` section naming that one module and its test files. The report prints, per
module, the mutants killed / survived / timed out and the names of the survivors
(``python -m mutmut show NAME`` in the module's work folder shows one).

Usage: ``python tools/mutation.py [MODULE ...] [--max-children N] [--work DIR] [--json FILE]``
(``make mutation`` runs every module; ``make mutation MODULES=engine/belief.py`` one).
docs/mutation.md lists the figures and the survivors judged equivalent, with why.
"""

from __future__ import annotations

import argparse
import json
import os
import shutil
import subprocess
import sys
import time
from dataclasses import asdict, dataclass, field
from pathlib import Path

ROOT = Path(__file__).resolve().parent.parent

# module (a file or a package folder) -> the fast test files that exercise it (and pytest
# options: the WordNet evaluation is a benchmark, minutes per mutant, not a unit test).
NOT_SLOW = ("-k", "not wordnet_names_only")
MEMORY_ONLY = ("-k", "not bolt and not protocol")  # the interpreter's cases, not the backends
LEARNER_PLATFORM = ("tests/test_learners_platform_pinned.py", "tests/test_learners.py",
                    "-k", "not pybullet_world")
MODULES: dict[str, tuple[str, ...]] = {
    "engine/belief.py": ("tests/test_beliefs.py", "tests/test_builder.py",
                         "tests/test_inference.py", *NOT_SLOW),
    "engine/builder.py": ("tests/test_builder_records.py", "tests/test_builder.py",
                          "tests/test_beliefs.py", "tests/test_documents.py",
                          "tests/test_feeds.py",
                          "tests/test_golden.py",  # the golden guard's path through run()
                          "tests/test_builder_fastpath.py",  # the bulk path = the general one
                          "-k", "not bolt"),
    "engine/kb.py": ("tests/test_kb.py", "tests/test_builder.py", "tests/test_documents.py"),
    "engine/feedback.py": ("tests/test_feedback_edits.py", "tests/test_beliefs.py",
                           "tests/test_documents.py", "tests/test_builder.py"),
    "engine/inference/": ("tests/test_inference.py", "tests/test_inference_explain.py",
                          "tests/test_inference_morphy.py", "tests/test_inference_undo.py",
                          "tests/test_inference_scores.py", "tests/test_inference_checks.py",
                          "tests/test_inference_resolve.py", "tests/test_inference_media.py",
                          "tests/test_inference_fig63.py",
                          "tests/test_inference_same_feed.py", "tests/test_handlers.py",
                          "tests/test_beliefs.py", "tests/test_documents.py",
                          # the 50-example property test of same-feed refs (7 s) is left out
                          "-k", "not wordnet_names_only and not bolt and not "
                          "refs_of_one_feed_never_share_a_node"),
    "rql/analyzer.py": ("tests/test_rql_types.py", "tests/test_rql_analyzer.py",
                        "tests/test_rql_conformance.py", "tests/test_rql_runtime.py",
                        *MEMORY_ONLY),
    # the matcher on both of its backends: the memory store natively and any store through
    # the protocol (ProtocolAccess); the Bolt cases run the Cypher generator instead
    "rql/matcher.py": ("tests/test_rql_conformance.py", "tests/test_rql_matcher.py",
                       "-k", "not bolt"),
    # the Bolt tests here only read the graph once it is loaded, so two test processes can
    # share the server; the one test that writes (hostile values) runs in make test only
    "rql/cypher.py": ("tests/test_cypher.py", "tests/test_cypher_results.py",
                      "-k", "not on_a_real_server"),
    "ingest/legacy.py": ("tests/test_legacy.py",),
    # the learner platform (the protocol, the registry, publishing) and the coactive update
    # rules, in process; the pybullet training run (16 s) and the long experiments stay out
    "learners/producer.py": (*LEARNER_PLATFORM,),
    "learners/publish.py": (*LEARNER_PLATFORM,),
    "learners/registry.py": (*LEARNER_PLATFORM,),
    "ingest/publish.py": (*LEARNER_PLATFORM,),
    "learners/coactive/algorithms.py": (
        "tests/test_learners_platform_pinned.py", "tests/test_learners_coactive.py",
        "-k", "not experiments_run and not pybullet and not manipulation_world and not "
              "cached_without and not regret"),
}
# modules whose tests need a real Bolt server: one ArcadeDB for the module's whole run
# (started here, given to pytest as --bolt-url; a JVM start per mutant would take longer
# than the tests). Their test selection must only read the server's graph after loading it.
BOLT_MODULES = frozenset({"rql/cypher.py"})
PACKAGES = ["engine", "rql", "ingest", "api", "learners", "planners"]
STATUSES = ("killed", "survived", "timeout", "no_tests", "suspicious", "skipped", "segfault")


@dataclass
class ModuleResult:
    module: str
    tests: list[str]
    counts: dict[str, int] = field(default_factory=dict)
    survivors: list[str] = field(default_factory=list)
    case_only: list[str] = field(default_factory=list)  # survivors that only change case
    seconds: float = 0.0
    error: str | None = None

    @property
    def total(self) -> int:
        return sum(self.counts.values())

    @property
    def score(self) -> float:
        """Killed share of the mutants that ran (timeouts count as killed, as mutmut does)."""
        done = self.total - self.counts.get("no_tests", 0) - self.counts.get("skipped", 0)
        caught = self.counts.get("killed", 0) + self.counts.get("timeout", 0)
        return caught / done if done else 0.0

    @property
    def score_without_case(self) -> float:
        """The score with the survivors that only change letter case left out (equivalent:
        SQLite ignores the case of keywords and names; docs/mutation.md)."""
        done = (self.total - self.counts.get("no_tests", 0) - self.counts.get("skipped", 0)
                - len(self.case_only))
        caught = self.counts.get("killed", 0) + self.counts.get("timeout", 0)
        return caught / done if done else 0.0


def tracked_files(root: Path) -> list[Path]:
    """What git would commit here (tracked and untracked, not ignored): the tree to copy."""
    out = subprocess.run(["git", "ls-files", "-co", "--exclude-standard", "-z"], cwd=root,
                         check=True, capture_output=True).stdout.decode()
    return [Path(p) for p in out.split("\0") if p and (root / p).is_file()]


def prepare(module: str, tests: tuple[str, ...], work: Path,
            pytest_args: tuple[str, ...] = ()) -> Path:
    """A fresh scratch copy of the tree whose pyproject.toml mutates only ``module``."""
    if work.exists():
        shutil.rmtree(work)
    for rel in tracked_files(ROOT):
        target = work / rel
        target.parent.mkdir(parents=True, exist_ok=True)
        shutil.copy2(ROOT / rel, target)
    only = f"{module.rstrip('/')}/*" if module.endswith("/") else module
    present = [t for t in tests if not t.endswith(".py") or (ROOT / t).exists()]
    # Everything else at the top (bench/, docs/, README.md ...): tests read some of it.
    also = sorted({rel.parts[0] for rel in tracked_files(ROOT) if len(rel.parts) > 1}
                  - set(PACKAGES) - {"tests"})
    section = (
        "\n[tool.mutmut]\n"
        f"source_paths = {json.dumps(PACKAGES)}\n"
        f"only_mutate = {json.dumps([only])}\n"
        f"also_copy = {json.dumps(also)}\n"
        f"pytest_add_cli_args_test_selection = {json.dumps(present)}\n"
        # each mutant forks from a server that has only collected the tests: mutmut's default
        # forks from the process that ran the clean tests, whose caches (rql's prepared
        # programs, lru_cache) hold code built before the mutant was switched on
        'process_isolation = "forkserver"\n'
        "pytest_add_cli_args = "
        f"{json.dumps(['-p', 'no:cacheprovider', '-q', '--timeout=300', *pytest_args])}\n"
    )
    with (work / "pyproject.toml").open("a", encoding="utf-8") as fh:
        fh.write(section)
    return work


def run_module(module: str, work_root: Path, max_children: int,
               without: frozenset[str] = frozenset(), only: tuple[str, ...] = ()
               ) -> ModuleResult:
    tests = tuple(t for t in MODULES[module] if t not in without)
    result = ModuleResult(module, [t for t in tests if not t.endswith(".py")
                                   or (ROOT / t).exists()])
    name = module.strip("/").replace("/", "_")
    if module not in BOLT_MODULES:
        return _run_in(result, prepare(module, tests, work_root / name), max_children, only)
    from engine.arcadedb import start_arcadedb

    root = work_root / f"{name}-arcadedb"
    if root.exists():  # a server keeps its first root password: start from a fresh folder
        shutil.rmtree(root)
    server = start_arcadedb(root)
    try:
        work = prepare(module, tests, work_root / name, ("--bolt-url", server.url))
        return _run_in(result, work, max_children, only)
    finally:
        server.stop()


def _run_in(result: ModuleResult, work: Path, max_children: int, only: tuple[str, ...]
            ) -> ModuleResult:
    """mutmut run, then its counts and survivors, in the prepared work folder."""
    mutmut = [sys.executable, "-m", "mutmut"]
    env = {**os.environ, "PYTHONDONTWRITEBYTECODE": "1"}
    t0 = time.perf_counter()
    log = work / "mutmut-run.log"  # mutmut's own progress, while it runs
    with log.open("w", encoding="utf-8") as out:
        run = subprocess.run([*mutmut, "run", "--max-children", str(max_children), *only],
                             cwd=work, env=env, stdout=out, stderr=subprocess.STDOUT)
    result.seconds = round(time.perf_counter() - t0, 1)
    subprocess.run([*mutmut, "export-cicd-stats"], cwd=work, env=env, capture_output=True)
    stats = work / "mutants" / "mutmut-cicd-stats.json"
    raw = json.loads(stats.read_text(encoding="utf-8")) if stats.exists() else None
    counts = {k: int(raw.get(k, 0)) for k in STATUSES} if raw is not None else None
    result.error = run_error(run.returncode, counts,
                             log.read_text(encoding="utf-8", errors="replace"))
    if result.error or counts is None:
        return result
    result.counts = counts
    listed = subprocess.run([*mutmut, "results"], cwd=work, env=env, capture_output=True,
                            text=True).stdout
    result.survivors = sorted(line.split(":")[0].strip() for line in listed.splitlines()
                              if line.strip().endswith(": survived"))
    result.case_only = sorted(name for name in result.survivors if case_only(
        subprocess.run([*mutmut, "show", name], cwd=work, env=env, capture_output=True,
                       text=True).stdout))
    return result


def run_error(returncode: int, counts: dict[str, int] | None, log: str) -> str | None:
    """Why a run has no figure, else None: no stats at all, or stats of zero mutants (mutmut
    stops before mutating when a clean test fails, and would otherwise read as 0 / 0)."""
    if counts is not None and sum(counts.values()):
        return None
    tail = " | ".join(log.strip().splitlines()[-15:])
    if counts is None:
        return f"mutmut run exited {returncode}: {tail}"
    return (f"mutmut ran no mutant (exit {returncode}; a failing clean test stops it before "
            f"mutating): {tail}")


def case_only(diff: str) -> bool:
    """A mutant that only changes the letter case of text (SQL keywords and names: SQLite
    ignores their case), which docs/mutation.md counts as equivalent."""
    removed = [ln[1:] for ln in diff.splitlines() if ln.startswith("-") and not ln.startswith("---")]
    added = [ln[1:] for ln in diff.splitlines() if ln.startswith("+") and not ln.startswith("+++")]
    return bool(removed) and removed != added and [r.lower() for r in removed] == [
        a.lower() for a in added]


def report(results: list[ModuleResult]) -> str:
    """One line per module (killed / survived / timed out of the total, the score, and the
    score without the letter-case survivors: ``-case``), then the survivors."""
    lines = [f"{'module':<22} {'killed':>6} {'surv.':>6} {'t/out':>6} {'other':>6} "
             f"{'total':>6} {'score':>6} {'secs':>6} {'-case':>6}"]
    for r in results:
        if r.error:
            lines.append(f"{r.module:<22} not run: {r.error}")
            continue
        c = r.counts
        other = r.total - c["killed"] - c["survived"] - c["timeout"]
        lines.append(f"{r.module:<22} {c['killed']:>6} {c['survived']:>6} {c['timeout']:>6} "
                     f"{other:>6} {r.total:>6} {r.score:>6.1%} {r.seconds:>6} "
                     f"{r.score_without_case:>6.1%}")
    for r in results:
        if r.survivors:
            lines.append(f"survivors in {r.module} ({len(r.case_only)} only change letter case): "
                         + ", ".join(r.survivors))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("modules", nargs="*", help=f"default: all of {', '.join(MODULES)}")
    ap.add_argument("--max-children", type=int, default=2, help="parallel test processes")
    ap.add_argument("--work", type=Path, default=Path(os.environ.get("TMPDIR", "/tmp"))
                    / "robobrain-mutation", help="scratch folder for the per-module copies")
    ap.add_argument("--json", type=Path, help="also write the results as JSON here")
    ap.add_argument("--without", action="append", default=[], metavar="TEST_FILE",
                    help="leave this test file out (a 'before' figure for new tests)")
    ap.add_argument("--only", action="append", default=[], metavar="PATTERN",
                    help="only the mutants whose names match (fnmatch), e.g. "
                         "'rql.analyzer.xǁ_Typerǁ*': part of a large module")
    args = ap.parse_args(argv)
    unknown = [m for m in args.modules if m not in MODULES]
    if unknown:
        ap.error(f"unknown module(s) {unknown}; known: {', '.join(MODULES)}")
    results = []
    for module in args.modules or list(MODULES):
        print(f"mutating {module} ...", flush=True)
        results.append(run_module(module, args.work, args.max_children,
                                  frozenset(args.without), tuple(args.only)))
        print(report(results[-1:]).splitlines()[1], flush=True)
    print()
    print(report(results))
    if args.json:
        args.json.write_text(json.dumps([asdict(r) | {"score": r.score, "score_without_case":
                                                      r.score_without_case} for r in results],
                                        indent=2), encoding="utf-8")
    return 1 if any(r.error for r in results) else 0


if __name__ == "__main__":
    raise SystemExit(main())
