"""How the graph builder reads its queue: a few documents at a time when no golden query checks
a batch as a whole (each body parsed just before it is applied, not a whole batch of large
bodies at once), the whole batch when one does, and never more than ``max_docs``."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import pytest

from api.runtime import open_engine
from engine.builder import FETCH, GraphBuilder
from engine.golden import KIND, golden_body
from engine.kb import KB, Document
from engine.memory import MemoryStore
from engine.settings import Settings
from ingest.documents import document_validators
from ingest.parser import submit_feeds


class CountingKB(KB):
    """A real SQLite KB that remembers how many documents each ``queued`` call asked for."""

    def __init__(self, path: Path) -> None:
        super().__init__(path)
        self.asked: list[int] = []

    def queued(self, limit: int) -> list[Document]:
        self.asked.append(limit)
        return super().queued(limit)


def feed(i: int) -> dict:
    return {"source": "s", "nodes": [{"handle": f"n{i}"}, {"handle": f"m{i}"}],
            "edges": [{"src": f"n{i}", "type": "SimilarTo", "dst": f"m{i}"}]}


@pytest.fixture
def kb(tmp_path: Path) -> Iterator[CountingKB]:
    k = CountingKB(tmp_path / "kb.sqlite")
    yield k
    k.close()


def test_the_queue_is_read_a_few_documents_at_a_time(kb: CountingKB) -> None:
    ids = [s.id for s in submit_feeds(kb, [feed(i) for i in range(10)])]
    builder = GraphBuilder(kb, MemoryStore(), validators=document_validators())
    report = builder.run(batch=64)
    assert report.applied == 10 and builder.store.count_edges() == 10
    assert max(kb.asked) == FETCH < 10  # never the whole batch of 64 at once
    assert [d.id for d in kb.applied()] == ids  # in submission order all the same


@pytest.mark.parametrize(("batch", "max_docs"), [(4, 10), (3, 7), (64, 5), (1, 2)])
def test_max_docs_is_exact_whatever_the_batch(kb: CountingKB, batch: int, max_docs: int) -> None:
    """A run of ``max_docs`` applies exactly that many (it once applied whole batches: 12 of
    ``batch=4, max_docs=10``), and the next run goes on where it stopped."""
    submit_feeds(kb, [feed(i) for i in range(12)])
    builder = GraphBuilder(kb, MemoryStore(), validators=document_validators())
    assert builder.run(batch=batch, max_docs=max_docs).applied == max_docs
    assert kb.queue_length() == 12 - max_docs
    assert builder.run(batch=batch).applied == 12 - max_docs
    assert builder.store.count_edges() == 12


def test_a_guarded_batch_is_read_whole(tmp_path: Path) -> None:
    """With a golden query in force the guard checks consecutive feeds together (one run of
    the queries per batch), so the builder reads the batch whole."""
    engine = open_engine(Settings(data_dir=tmp_path / "data", starter_knowledge="none"))
    try:
        submit_feeds(engine.kb, [feed(0)])
        engine.drain()
        body = golden_body("n0", "fetch ({handle: 'n0'})", {"at_least": 1}, user="op", nonce="1")
        engine.kb.submit(KIND, body, source="op")
        engine.drain()
        asked: list[int] = []
        inner = engine.kb.queued

        def counted(limit: int) -> list[Document]:
            asked.append(limit)
            return inner(limit)

        engine.kb.queued = counted  # type: ignore[method-assign]
        submit_feeds(engine.kb, [feed(i) for i in range(1, 11)])
        report = engine.drain()
        assert report.applied == 10 and asked[0] == engine.settings.builder_batch > FETCH
    finally:
        engine.close()
