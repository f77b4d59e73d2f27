"""``robobrain ingest wordnet`` with the builder in a spawned worker process
(``engine.pipeline``), tried with real processes: the same graph, ops log and snapshot as the
sequential path; a worker that is killed or fails loses nothing and a later ``worker``
finishes the job; a bad feed stops the stream as it does sequentially; another builder holding
the lease gets the feeds instead of a worker."""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import pytest
from typer.testing import CliRunner

from api.cli import EXIT_FAILURE, app
from api.runtime import open_engine
from engine.kb import KB
from engine.pipeline import WorkerFailed, ingest_pipelined
from engine.runtime import Engine
from engine.settings import Settings
from engine.store import graph_signature
from ingest import wordnet
from ingest.errors import FeedError
from ingest.parser import submit_feeds
from ingest.wordnet_db import WORDNET_DIR, WordNetError

ROOT = Path(__file__).parent.parent
LIMIT = 6000  # three feeds of 2000 synsets


def cli(data: Path, *args: str, **env: str) -> Any:
    return CliRunner().invoke(app, ["--data-dir", str(data), *args], env=env or None,
                              catch_exceptions=False)


def settings(data: Path) -> Settings:
    return Settings(data_dir=data, starter_knowledge="none")


def state(data: Path) -> dict[str, Any]:
    """What must not depend on the path taken: the graph (records by value; created and
    updated times are the feeds' arrival times, so they are left out), the ops log, the
    applied order, and the graph a cold start loads from the snapshot alone."""
    kb = KB(data / "kb.sqlite")
    order = sorted((d.applied_order, d.id, d.status) for d in kb.list_documents(limit=1000))
    kb.close()
    db = sqlite3.connect(data / "kb.sqlite")  # the log as stored, every record's fields
    ops = [(doc_id, untimed(json.loads(text)))
           for doc_id, text in db.execute("SELECT doc_id, ops FROM ops ORDER BY seq")]
    db.close()
    engine = Engine(settings(data))
    loaded = {k: engine.loaded[k] for k in ("from", "snapshot_order", "replayed")}
    graph = untimed(list(graph_signature(engine.store)))
    engine.close()
    return {"ops": ops, "order": order, "loaded": loaded, "graph": graph}


TIMED = ("created_at", "updated_at", "after")


def untimed(value: Any) -> Any:
    """``value`` without its ``created_at`` / ``updated_at`` fields, at any depth: a merge or
    split record keeps the nodes it changed with their times, and ``after``, their digest."""
    if isinstance(value, dict):
        return {k: untimed(v) for k, v in value.items() if k not in TIMED}
    if isinstance(value, list | tuple):
        return [untimed(v) for v in value]
    return value


def messages(result: Any) -> list[str]:
    """The command's own lines on stderr (not the progress bars)."""
    return [line for line in result.stderr.splitlines() if "━" not in line and line.strip()]


@pytest.fixture(scope="module")
def sequential(tmp_path_factory: pytest.TempPathFactory) -> tuple[list[str], dict[str, Any]]:
    data = tmp_path_factory.mktemp("sequential") / "data"
    result = cli(data, "ingest", "wordnet", "--limit", str(LIMIT), "--sequential")
    assert result.exit_code == 0, result.output
    return messages(result), state(data)


def test_pipelined_equals_sequential(tmp_path: Path, sequential) -> None:
    """Same lines printed, same graph, ops log, order and snapshot (a cold start loads the
    snapshot and replays nothing)."""
    result = cli(tmp_path / "data", "ingest", "wordnet", "--limit", str(LIMIT))
    assert result.exit_code == 0, result.output
    assert "building graph (worker)" in result.stderr  # the worker's progress bar
    lines, reference = sequential
    assert messages(result) == lines
    assert lines[-1].startswith("applied 3 feed(s), rejected 0; graph: ")
    got = state(tmp_path / "data")
    assert got["loaded"] == {"from": "snapshot", "snapshot_order": 3, "replayed": 0}
    assert got == reference
    again = cli(tmp_path / "data", "ingest", "wordnet", "--limit", str(LIMIT))
    assert messages(again) == ["3 feed(s) in the KB, 0 new, 3 already there"]
    assert state(tmp_path / "data") == reference


def test_pipelined_names_only_equals_sequential(tmp_path: Path) -> None:
    """Names-only feeds go through the inference (merge and split decisions that depend on
    what was applied before): the same decisions in the worker as in one process."""
    got = []
    for mode in ("--sequential", None):
        data = tmp_path / f"data{len(got)}"
        result = cli(data, "ingest", "wordnet", "--names-only", "--limit", "4000",
                     *([mode] if mode else []))
        assert result.exit_code == 0, result.output
        got.append((messages(result), state(data)))
    assert got[0] == got[1]


def robobrain(data: Path, *args: str) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", "from api.cli import app; app(prog_name='robobrain')",
         "--data-dir", str(data), *args],
        env={**os.environ, "ROBOBRAIN_STARTER_KNOWLEDGE": "none"}, cwd=ROOT,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def worker_of(proc: subprocess.Popen, data: Path, ready: Callable[[dict[str, int]], bool],
              deadline: float) -> int | None:
    """The pid of ``proc``'s builder worker once it holds the lease and the KB's counts are
    ``ready`` (None if the command ended or the deadline passed first)."""
    while proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.002)
        if not (data / "kb.sqlite").exists():
            continue
        kb = KB(data / "kb.sqlite")
        lease, counts = kb.builder_lease(), kb.counts()
        kb.close()
        if lease is not None and lease.pid != proc.pid and ready(counts):
            return lease.pid
    return None


def test_a_killed_worker_loses_nothing_and_a_worker_finishes(tmp_path: Path,
                                                             sequential) -> None:
    """SIGKILL the builder worker once it has applied a feed: the command exits 1 naming it,
    every feed is in the KB (applied or queued), and ``robobrain worker`` ends with the
    sequential path's graph, log and snapshot."""
    data = tmp_path / "data"
    proc = robobrain(data, "ingest", "wordnet", "--limit", str(LIMIT))
    killed = worker_of(proc, data, lambda counts: counts.get("applied", 0) >= 1,
                       time.monotonic() + 120)
    if killed is not None:
        os.kill(killed, signal.SIGKILL)
    _, stderr = proc.communicate(timeout=120)
    assert killed is not None, f"the worker finished before it could be killed: {stderr}"
    assert proc.returncode == EXIT_FAILURE, stderr
    assert f"the graph builder worker (pid {killed}) was killed (SIGKILL)" in stderr
    assert "3 feed(s) in the KB, 3 new" in stderr and "robobrain worker" in stderr
    kb = KB(data / "kb.sqlite")
    counts = kb.counts()
    kb.close()
    assert counts.get("applied", 0) >= 1 and sum(counts.values()) == 3, counts
    assert cli(data, "worker").exit_code == 0
    assert state(data) == sequential[1]


def _failing_engine(s: Settings) -> Engine:
    """The command's engine, whose KB fails the second time the builder records a feed
    (a fault injected into the real worker process)."""
    engine = open_engine(s)
    mark, calls = engine.kb.mark_applied, [0]

    def failing(doc_id: str, ops: list) -> None:
        calls[0] += 1
        if calls[0] == 2:
            raise RuntimeError("disk on fire")
        mark(doc_id, ops)

    engine.kb.mark_applied = failing  # type: ignore[method-assign]
    return engine


def test_a_failing_worker_says_why_and_a_worker_finishes(tmp_path: Path, sequential) -> None:
    data = tmp_path / "data"
    with pytest.raises(WorkerFailed) as failed:
        ingest_pipelined(settings(data), wordnet.wordnet_feeds(limit=LIMIT),
                         submit=submit_feeds, open_engine=_failing_engine)
    assert "failed: RuntimeError: disk on fire" in str(failed.value)
    assert len(failed.value.submitted) == 3 and failed.value.queued == 2
    assert cli(data, "worker").exit_code == 0
    assert state(data) == sequential[1]


def test_a_bad_feed_stops_the_stream_as_sequentially(tmp_path: Path) -> None:
    """The same error as submitting one by one; what came before it is in the KB (applied by
    the worker), nothing after it is."""
    feeds = list(wordnet.wordnet_feeds(limit=4000))
    bad = {"source": "s", "nodes": [{"handle": "a"}],
           "edges": [{"src": "a", "type": "NoSuchType", "dst": "a"}]}
    stream = [feeds[0], bad, feeds[1]]
    alone = KB(tmp_path / "alone.sqlite")
    with pytest.raises(FeedError) as one_by_one:
        for feed in stream:
            submit_feeds(alone, [feed])
    alone.close()
    data = tmp_path / "data"
    with pytest.raises(FeedError) as pipelined:
        ingest_pipelined(settings(data), iter(stream), submit=submit_feeds,
                         open_engine=open_engine)
    assert str(pipelined.value) == str(one_by_one.value)
    kb = KB(data / "kb.sqlite")
    assert kb.counts() == {"applied": 1} and kb.queue_length() == 0
    kb.close()


def test_a_malformed_wordnet_line_fails_both_paths_alike(tmp_path: Path) -> None:
    """A corrupt data.noun: the same WordNetError from both paths, the same feeds in the KB."""
    wn = tmp_path / "wordnet"
    wn.mkdir()
    for f in Path(WORDNET_DIR).iterdir():
        if f.is_file() and f.name != "data.noun":
            (wn / f.name).symlink_to(f)
    lines = Path(WORDNET_DIR, "data.noun").read_text().splitlines(keepends=True)
    synsets = [i for i, line in enumerate(lines) if not line.startswith("  ")]
    victim = synsets[4500]  # in the third feed of 2000 synsets
    head = lines[victim].split(" ")
    head[3] = "zz"  # the word count is hex: not a number
    lines[victim] = " ".join(head)
    (wn / "data.noun").write_text("".join(lines))
    errors, kept = [], []
    for mode in ("--sequential", None):
        data = tmp_path / f"data{len(errors)}"
        with pytest.raises(WordNetError) as raised:
            cli(data, "ingest", "wordnet", "--limit", str(LIMIT), *([mode] if mode else []),
                ROBOBRAIN_WORDNET_DIR=str(wn))
        errors.append(str(raised.value))
        kb = KB(data / "kb.sqlite")
        kept.append(sorted(d.id for d in kb.list_documents(limit=10)))
        kb.close()
    assert errors[0] == errors[1] and "malformed data line" in errors[0]
    assert kept[0] == kept[1] and len(kept[0]) == 2


def test_another_builder_gets_the_feeds(tmp_path: Path) -> None:
    """With the lease held elsewhere (a running service or worker), no worker is started:
    the feeds are queued for that builder and the command says so."""
    data = tmp_path / "data"
    holder = KB(data / "kb.sqlite")
    assert holder.acquire_builder().mine
    result = cli(data, "ingest", "wordnet", "--limit", "2000")
    assert result.exit_code == 0, result.output
    assert messages(result)[-1] == (f"queued: {holder.builder_lease().describe()} is the "
                                    "builder and applies them")
    assert holder.counts() == {"queued": 1} and holder.builder_lease().mine
    holder.close()
    assert cli(data, "worker").exit_code == 0
    kb = KB(data / "kb.sqlite")
    assert kb.counts() == {"applied": 1}
    kb.close()


def alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie left by its dead parent does not)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rsplit(")", 1)[1].split()[0] not in ("Z", "X")


def test_a_worker_whose_producer_dies_applies_what_was_accepted(tmp_path: Path) -> None:
    """SIGKILL the command (the producer) while its worker builds: the worker applies every
    feed the KB accepted, saves the snapshot and exits."""
    data = tmp_path / "data"
    proc = robobrain(data, "ingest", "wordnet", "--limit", str(LIMIT))
    deadline = time.monotonic() + 120
    worker = worker_of(proc, data, lambda counts: sum(counts.values()) >= 1, deadline)
    if worker is not None:
        proc.kill()
    proc.communicate(timeout=60)
    assert worker is not None, "the command ended before its worker could be seen"
    while alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(worker), "the worker did not exit after its producer died"
    kb = KB(data / "kb.sqlite")
    counts, submitted = kb.counts(), kb.queue_length()
    kb.close()
    assert submitted == 0 and set(counts) == {"applied"}, counts
    assert state(data)["loaded"] == {"from": "snapshot", "snapshot_order": counts["applied"],
                                     "replayed": 0}


def test_pipelined_on_a_postgresql_kb(tmp_path: Path, postgres_url: str) -> None:
    """The worker opens the same KB from the settings: a PostgreSQL KB gets the graph and
    the snapshot a sequential ingest into the embedded KB gets."""
    result = cli(tmp_path / "pg", "ingest", "wordnet", "--limit", "4000",
                 ROBOBRAIN_KB=postgres_url)
    assert result.exit_code == 0, result.output
    assert messages(result)[-1].startswith("applied 2 feed(s), rejected 0")
    assert not (tmp_path / "pg" / "kb.sqlite").exists()  # nothing went to an embedded KB
    reference = cli(tmp_path / "sqlite", "ingest", "wordnet", "--limit", "4000", "--sequential")
    assert messages(reference) == messages(result)
    graphs = []
    for data, kb in ((tmp_path / "pg", postgres_url), (tmp_path / "sqlite", "sqlite")):
        engine = Engine(Settings(data_dir=data, kb=kb, starter_knowledge="none"))
        assert engine.loaded["from"] == "snapshot" and engine.loaded["replayed"] == 0
        graphs.append(untimed(list(graph_signature(engine.store))))
        engine.close()
    assert graphs[0] == graphs[1]


def test_one_core_takes_the_sequential_path(tmp_path: Path) -> None:
    """A process allowed one core only builds in itself: a worker beside it would only add
    its start-up and the bodies read back to the same core."""
    proc = subprocess.Popen(
        [sys.executable, "-c", "from api.cli import app; app(prog_name='robobrain')",
         "--data-dir", str(tmp_path / "data"), "ingest", "wordnet", "--limit", "2000"],
        env={**os.environ, "ROBOBRAIN_STARTER_KNOWLEDGE": "none"}, cwd=ROOT,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
        preexec_fn=lambda: os.sched_setaffinity(0, {min(os.sched_getaffinity(0))}))
    _, stderr = proc.communicate(timeout=120)
    assert proc.returncode == 0, stderr
    assert "building graph" in stderr and "(worker)" not in stderr
    assert "applied 1 feed(s), rejected 0" in stderr


def test_a_running_worker_applies_what_the_command_submits(tmp_path: Path) -> None:
    """``robobrain worker --forever`` holds the lease: the command starts no worker of its
    own, says who builds, and that process applies the feed."""
    data = tmp_path / "data"
    KB(data / "kb.sqlite").close()
    running = robobrain(data, "worker", "--forever", "--poll", "0.05")
    try:
        deadline = time.monotonic() + 60
        lease = None
        while lease is None and time.monotonic() < deadline:
            time.sleep(0.05)
            kb = KB(data / "kb.sqlite")
            lease = kb.builder_lease()
            kb.close()
        assert lease is not None and lease.pid == running.pid
        result = cli(data, "ingest", "wordnet", "--limit", "2000")
        assert result.exit_code == 0, result.output
        assert messages(result)[-1] == (f"queued: {lease.describe()} is the builder and "
                                        "applies them")
        counts: dict[str, int] = {}
        while counts != {"applied": 1} and time.monotonic() < deadline:
            time.sleep(0.05)
            kb = KB(data / "kb.sqlite")
            counts = kb.counts()
            kb.close()
        assert counts == {"applied": 1}
    finally:
        running.terminate()
        running.communicate(timeout=60)


def spawned_child(pid: int) -> int | None:
    """The multiprocessing child of ``pid`` (the builder worker), if it runs yet."""
    for stat in Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
            cmdline = (stat.parent / "cmdline").read_bytes()
        except OSError:
            continue
        if int(fields[1]) == pid and b"spawn_main" in cmdline:
            return int(stat.parent.name)
    return None


@pytest.mark.parametrize("moment", ["starting", "building"])
def test_ctrl_c_stops_both_and_a_worker_finishes(tmp_path: Path, sequential,
                                                 moment: str) -> None:
    """SIGINT to the command's process group (a Ctrl-C) while its worker starts, or once it
    has applied a feed: the worker, which starts with SIGINT ignored, stops after the feed it
    is applying (no traceback), both exit, the lease is free, and the same ingest again
    finishes the job with the sequential path's graph, log and snapshot."""
    data = tmp_path / "data"
    proc = subprocess.Popen(
        [sys.executable, "-c", "from api.cli import app; app(prog_name='robobrain')",
         "--data-dir", str(data), "ingest", "wordnet", "--limit", str(LIMIT)],
        env={**os.environ, "ROBOBRAIN_STARTER_KNOWLEDGE": "none"}, cwd=ROOT,
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True, start_new_session=True,
        preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    worker = None
    deadline = time.monotonic() + 120
    while worker is None and proc.poll() is None and time.monotonic() < deadline:
        time.sleep(0.002)
        if moment == "starting":
            worker = spawned_child(proc.pid)
        elif (data / "kb.sqlite").exists():
            kb = KB(data / "kb.sqlite")
            lease, counts = kb.builder_lease(), kb.counts()
            kb.close()
            if lease is not None and lease.pid != proc.pid and counts.get("applied", 0) >= 1:
                worker = lease.pid
        if worker is not None:
            os.killpg(proc.pid, signal.SIGINT)
    _, stderr = proc.communicate(timeout=120)
    assert worker is not None, f"the ingest finished before the interrupt: {stderr}"
    assert proc.returncode != 0
    while alive(worker) and time.monotonic() < deadline:
        time.sleep(0.05)
    assert not alive(worker) and "Traceback" not in stderr, stderr
    kb = KB(data / "kb.sqlite")
    assert kb.builder_lease() is None
    kb.close()
    again = cli(data, "ingest", "wordnet", "--limit", str(LIMIT))
    assert again.exit_code == 0, again.output
    assert state(data) == sequential[1]


MAIN_SCRIPT = '''
import os, sys
from pathlib import Path

marker_dir = Path(sys.argv[1])
if __name__ != "__main__":  # run again in a spawned child (as __mp_main__)
    (marker_dir / f"main-run-in-{os.getpid()}").touch()


def local_opener(settings):
    from api.runtime import open_engine
    return open_engine(settings)


if __name__ == "__main__":
    from api.runtime import open_engine
    from engine.pipeline import ingest_pipelined
    from engine.settings import Settings
    from ingest import wordnet
    from ingest.parser import submit_feeds

    opener = local_opener if sys.argv[2] == "local" else open_engine
    result = ingest_pipelined(Settings(data_dir=marker_dir / "data", starter_knowledge="none"),
                              wordnet.wordnet_feeds(limit=300), submit=submit_feeds,
                              open_engine=opener)
    print(result.report.applied, result.edges)
'''


@pytest.mark.parametrize("opener", ["library", "local"])
def test_the_worker_runs_the_main_script_only_when_it_needs_it(tmp_path: Path,
                                                              opener: str) -> None:
    """A spawned worker runs the parent's main script again only when something handed to it
    is defined there: ``robobrain``'s main is the whole CLI, which the worker never uses."""
    script = tmp_path / "main_script.py"
    script.write_text(MAIN_SCRIPT)
    done = subprocess.run([sys.executable, str(script), str(tmp_path), opener], cwd=ROOT,
                          capture_output=True, text=True, timeout=120, check=False)
    assert done.returncode == 0, done.stderr
    applied, edges = map(int, done.stdout.split())
    assert applied == 1 and edges > 300
    ran = list(tmp_path.glob("main-run-in-*"))
    assert len(ran) == (1 if opener == "local" else 0), ran
