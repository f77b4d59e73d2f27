"""A throwaway PostgreSQL cluster for the PostgreSQL KB tests (``engine.pg_local``: ``initdb``
+ ``pg_ctl`` on a free port in a temporary directory), started once per test session and
stopped at its end; each test gets a database of its own (``postgres_url``).

Why a real server and not a fake: the KB's guarantees (one transaction per feed, the lease
row locked ``FOR UPDATE``) are PostgreSQL's, so only PostgreSQL can prove them. Missing
binaries fail the tests with how to install them; they are never skipped.
"""

from __future__ import annotations

from collections.abc import Iterator

import pytest

from engine.pg_local import LocalPostgres, PostgresError, start_postgres


@pytest.fixture(scope="session")
def postgres_server() -> Iterator[LocalPostgres]:
    """The PostgreSQL cluster of this test session (``.url``: no database)."""
    try:
        server = start_postgres()
    except PostgresError as exc:
        pytest.fail(str(exc), pytrace=False)
    try:
        yield server
    finally:
        server.stop()


@pytest.fixture
def postgres_url(postgres_server: LocalPostgres) -> str:
    """The URL of an empty database of its own for one test."""
    return postgres_server.new_database()
