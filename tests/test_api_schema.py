"""Schemathesis against the published OpenAPI schema: generated requests (valid and not) to
every operation never get a 5xx, and answers match their declared schema and status codes.
Bounded: a few examples per operation, on a small seeded store. The rate limiter is off for
the generated calls (they would otherwise test the limiter, not the routes); the 429 it
answers is checked against the schema on its own app."""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from fastapi.testclient import TestClient
from fixtures_api import KEYS, seed
from hypothesis import HealthCheck, settings
from schemathesis.checks import (
    content_type_conformance,
    not_a_server_error,
    response_schema_conformance,
    status_code_conformance,
)

from api.app import create_app
from engine.runtime import Engine
from engine.settings import Settings

MAX_EXAMPLES = 12


def _app(root: Path, rate_limit_per_s: float = 0.0):
    s = Settings(data_dir=root, starter_knowledge="none", api_keys=KEYS,
                 anonymous_role="contribute", sync_interval_s=0.05, max_request_bytes=256_000,
                 media_max_bytes=64_000, apply_wait_s=2.0, rate_limit_per_s=rate_limit_per_s)
    eng = Engine(s)
    seed(eng)
    return create_app(s, eng), eng


@schemathesis.serializer("application/x-ndjson")
def _json_lines(ctx: object, value: object) -> bytes:
    return value.encode() if isinstance(value, str) else json.dumps(value).encode()


_root = Path(tempfile.mkdtemp(prefix="robobrain-schema-"))
APP, ENGINE = _app(_root)
schema = schemathesis.openapi.from_asgi("/openapi.json", APP)


@pytest.fixture(scope="module", autouse=True)
def running_app() -> Iterator[None]:
    """Run the app's lifespan (service, sync thread) around every generated call."""
    with TestClient(APP):
        yield
    ENGINE.close()
    shutil.rmtree(_root, ignore_errors=True)


@schema.parametrize()
@settings(max_examples=MAX_EXAMPLES, deadline=None,
          suppress_health_check=list(HealthCheck))
def test_no_server_errors(case: schemathesis.Case) -> None:
    headers = {"X-API-Key": "admin-key"} if case.path.startswith("/admin") else None
    response = case.call(headers=headers)
    case.validate_response(response, checks=[not_a_server_error, status_code_conformance, content_type_conformance, response_schema_conformance])


def test_every_guarded_operation_documents_429() -> None:
    """The limiter answers before any route runs; the schema must still say it may."""
    paths = APP.openapi()["paths"]
    for path, operations in paths.items():
        for method, operation in operations.items():
            documented = "429" in operation["responses"]
            assert documented == (path not in ("/healthz", "/readyz")), (method, path)
            if documented:
                assert "Retry-After" in operation["responses"]["429"]["headers"]


def test_a_rate_limited_answer_conforms_to_the_schema(tmp_path: Path) -> None:
    app, engine = _app(tmp_path, rate_limit_per_s=0.5)  # a burst of one: /openapi.json's
    limited = schemathesis.openapi.from_asgi("/openapi.json", app)
    edit = {"op": "add_node", "node": {"handle": "sweet_tea", "name": "sweet tea",
                                       "type": "Object"}}
    cases = [limited["/stats"]["GET"].Case(), limited["/edits"]["POST"].Case(body=edit)]
    try:
        with TestClient(app):
            statuses = []
            for case in cases:
                response = case.call()
                statuses.append(response.status_code)
                case.validate_response(response, checks=[
                    status_code_conformance, content_type_conformance,
                    response_schema_conformance])
    finally:
        engine.close()
    assert statuses[-1] == 429, statuses
