"""Schemathesis against a real ``robobrain serve`` on loopback: every generated write or query
(the operations that take a body) gets no 5xx over a real HTTP connection, and the server
logs no traceback. Bounded: a few examples per operation (about half a minute).

The in-process run over every operation is tests/test_api_schema.py; this one adds the real
transport, where a 500 used to drop the keep-alive connection."""

from __future__ import annotations

import json
import shutil
import tempfile
from collections.abc import Iterator
from pathlib import Path

import pytest
import schemathesis
from fixtures_api import KEYS, seed, start_server, stop_server
from hypothesis import HealthCheck, settings
from schemathesis.checks import not_a_server_error

from api.app import create_app
from engine.runtime import Engine
from engine.settings import Settings

MAX_EXAMPLES = 6
BODY_METHODS = ["POST", "PUT"]

_root = Path(tempfile.mkdtemp(prefix="robobrain-live-schema-"))
_SETTINGS = Settings(data_dir=_root / "data", starter_knowledge="none", api_keys=KEYS,
                     anonymous_role="contribute")
schema = schemathesis.openapi.from_dict(create_app(_SETTINGS).openapi()).include(
    method=BODY_METHODS)


@schemathesis.serializer("application/x-ndjson")
def _json_lines(ctx: object, value: object) -> bytes:
    return value.encode() if isinstance(value, str) else json.dumps(value).encode()


@pytest.fixture(scope="module")
def live_url() -> Iterator[str]:
    eng = Engine(_SETTINGS)
    seed(eng)
    eng.close()
    env = {"ROBOBRAIN_API_KEYS": json.dumps(KEYS), "ROBOBRAIN_ANONYMOUS_ROLE": "contribute",
           "ROBOBRAIN_APPLY_WAIT_S": "1"}
    proc, url = start_server(_SETTINGS.data_dir, env=env)
    try:
        yield url
    finally:
        out = stop_server(proc)
        shutil.rmtree(_root, ignore_errors=True)
        assert "Traceback" not in out, out[-3000:]


@schema.parametrize()
@settings(max_examples=MAX_EXAMPLES, deadline=None, suppress_health_check=list(HealthCheck))
def test_no_server_errors_over_http(case: schemathesis.Case, live_url: str) -> None:
    headers = {"X-API-Key": "admin-key"} if case.path.startswith("/admin") else None
    response = case.call(base_url=live_url, headers=headers, timeout=30)
    case.validate_response(response, checks=[not_a_server_error])
