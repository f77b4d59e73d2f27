"""Shared pytest fixtures. Each area keeps its fixtures in a plugin module listed here."""

from __future__ import annotations

pytest_plugins = [
    "fixtures_api",  # api_settings, seeded_engine, client, keyed_client, live_server
    "fixtures_core",  # settings, engine (tmp data dir), legacy_example, chain_feed
    "fixtures_s3",  # s3_server, s3_client, s3_prefix: moto_server on loopback (media store tests)
    "fixtures_bolt",  # bolt_server (ArcadeDB, once per run), bolt_store, store[memory|bolt]
    "fixtures_rql",  # rql_store[memory|memory-protocol]: the RQL conformance backends
    "fixtures_postgres",  # postgres_server (initdb + pg_ctl, once per run), postgres_url
]
