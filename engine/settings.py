"""One settings object: the only place that reads the environment (prefix ROBOBRAIN_)."""

from __future__ import annotations

from functools import lru_cache
from pathlib import Path
from typing import Literal

from pydantic import Field, field_validator, model_validator
from pydantic_settings import BaseSettings, SettingsConfigDict


class Settings(BaseSettings):
    model_config = SettingsConfigDict(env_prefix="ROBOBRAIN_", env_file=None, extra="ignore")

    data_dir: Path = Field(Path("data"), description="KB, snapshot and local media live here")
    kb: str = Field(
        "sqlite", description="the KB: 'sqlite' (embedded, data_dir/kb.sqlite) or a "
        "postgresql://user:pass@host:port/db URL that several API processes and workers on "
        "several hosts share (docs/deploy.md)"
    )
    graph: str = Field(
        "memory",
        description="graph store: 'memory' (embedded, in this process) or bolt://user:pass@host:port/db",
    )
    graph_user: str | None = Field(None, description="Bolt user when the graph URL has none")
    graph_password: str | None = Field(
        None, description="Bolt password when the graph URL has none (any characters)"
    )
    graph_database: str | None = Field(
        None, description="Bolt database when the graph URL names none (default: the server's)"
    )
    media: str = Field(
        "file", description="media store: 'file' (data_dir/media) or s3://bucket/prefix"
    )
    s3_endpoint_url: str | None = Field(None, description="endpoint of an S3-compatible server")
    s3_public_endpoint_url: str | None = Field(
        None,
        description="S3 endpoint written into presigned media URLs when clients reach S3 at "
        "another address than the server does (default: s3_endpoint_url)",
    )
    s3_access_key_id: str | None = Field(None, description="S3 access key id")
    s3_secret_access_key: str | None = Field(None, description="S3 secret access key")
    s3_region: str = Field("us-east-1", description="S3 region")
    media_max_bytes: int = Field(
        64 * 1024 * 1024, ge=1, description="largest accepted media object (bytes)"
    )
    media_inline_types: list[str] = Field(
        default_factory=lambda: ["image/png", "image/jpeg", "image/gif", "image/webp",
                                 "image/bmp", "text/plain", "application/json"],
        description="MIME types GET /media shows inline, as JSON list; any other type (HTML, "
        "SVG, scripts) is served as an attachment, always with nosniff and a sandboxing CSP",
    )
    s3_presign_expires_s: int = Field(
        3600, ge=1, le=7 * 24 * 3600, description="lifetime of presigned S3 media URLs (s)"
    )
    default_source_trust: float = Field(
        0.6, ge=0.0, le=1.0, description="prior trust of a source that has none set"
    )
    inference_media: bool = Field(
        True, description="the resolver also compares a name-only mention's images with each "
        "candidate's (DeepFeature vectors in the media store, docs/multimodal.md)"
    )
    builder_batch: int = Field(
        64, ge=1, description="feeds the graph builder applies per batch (golden queries check "
        "a batch as a whole; without any, the queue is read a few feeds at a time)")
    builder_batch_max_s: float = Field(
        0.05, gt=0, description="the builder holds the graph's write lock about this long per "
        "batch (fewer feeds when they are large), so readers get in between batches"
    )
    snapshot_every_ops: int = Field(
        1_000_000, ge=1, description="write a memory snapshot after this many new ops"
    )
    asof_snapshot_every: int = Field(
        500, ge=1, description="as-of answers (docs/asof.md): an interval snapshot of the past "
        "graph every this many KB positions (data_dir/asof), so an as-of question replays at "
        "most this many documents"
    )
    asof_cache_size: int = Field(
        2, ge=0, description="past graphs kept built in memory for as-of answers and exports "
        "(an LRU; 0: none)"
    )
    starter_knowledge: str = Field(
        "wordnet", description="knowledge loaded on first start: 'wordnet' or 'none'"
    )
    starter_wordnet_limit: int | None = Field(
        None, ge=1, description="load only the first N WordNet synsets (demos, tests)"
    )
    wordnet_dir: Path = Field(Path("/usr/share/wordnet"), description="WordNet 3.0 dict files")
    rql_default_limit: int = Field(1000, ge=1, description="RQL answer size unless asked")
    rql_max_limit: int = Field(100_000, ge=1, description="largest RQL answer")
    rql_max_path_length: int = Field(6, ge=1, description="longest variable-length path")
    rql_time_budget_s: float = Field(
        5.0, gt=0, description="RQL evaluation time budget (s); a run stops within it plus "
        "10 % (at least 50 ms) of slack, truncated or with a limit error"
    )
    rql_memory_budget_bytes: int = Field(
        64 * 1024 * 1024, ge=1024,
        description="estimated bytes of the values one RQL run may make (lists, strings, "
        "matches); over it the run stops with a limit error",
    )
    rql_max_concurrent_per_key: int = Field(
        4, ge=1, description="RQL requests one API key (or one keyless client address) may "
        "have running at once; more answer 429 with Retry-After"
    )
    rql_max_long_runs: int = Field(
        1, ge=0, description="RQL programs past 10 ms (or programs over 4 KB being parsed) "
        "that may go on at once in one server process; the others wait their turn within "
        "their own time budget; 0: no limit"
    )
    gaps_belief_below: float = Field(
        0.0, ge=0, le=1, description="an RQL answer whose every value has a belief below this "
        "counts as a gap (GET /gaps) like an empty one; 0: only empty answers count"
    )
    rql_slow_lane: bool = Field(
        True, description="run RQL programs past 10 ms of CPU (and new programs over 4 KB), and "
        "parse feed bodies over 256 KB, in a separate, lower-priority process with its own copy "
        "of the graph, started on the first need, so that they cannot stall the server "
        "(docs/api.md); false: all of it runs in the server (long runs take turns)"
    )
    rate_limit_per_s: float = Field(
        200.0, ge=0, description="requests per second one API key (or keyless client address) "
        "may make, with bursts of twice that; more answer 429 with Retry-After; 0: no limit"
    )
    host: str = Field("127.0.0.1", description="address the API listens on")
    port: int = Field(8000, description="port the API listens on")
    workers: int = Field(1, ge=1, le=64, description="API server processes (serve --workers)")
    environment: Literal["development", "production"] = Field(
        "development", description="'production' refuses unsafe settings (no keys, open writes)"
    )
    api_keys: dict[str, Literal["read", "contribute", "admin"]] = Field(
        default_factory=dict,
        description="API key -> role, as JSON: {\"k1\": \"admin\", \"k2\": \"contribute\"}",
    )
    anonymous_role: Literal["none", "read", "contribute"] | None = Field(
        None,
        description="role of requests without a key; unset: 'contribute' for a development "
        "server on loopback with no keys configured, else 'read'",
    )
    cors_origins: list[str] = Field(
        default_factory=list, description="origins allowed by CORS, as JSON list; '*' for any"
    )
    max_request_bytes: int = Field(
        16 * 1024 * 1024, ge=1024, description="largest request body except media uploads"
    )
    input_max_depth: int = Field(
        64, ge=2, le=200,
        description="deepest nesting of JSON values accepted from outside (feeds, edits, "
        "feedback, RQL params); deeper input is refused with 422 (engine/input_policy.py)",
    )
    builder_mode: Literal["auto", "external"] = Field(
        "auto",
        description="'auto': one API process applies the queue in a background thread; "
        "'external': a separate `robobrain worker --forever` does",
    )
    builder_lease_s: float = Field(
        30.0, ge=1, le=3600,
        description="the KB's builder lease lasts this long unless renewed (a heartbeat "
        "renews it every third of it); a crashed builder's lease is free at once on its own "
        "host, after this elsewhere",
    )
    sync_interval_s: float = Field(
        0.25, gt=0, le=60, description="how often API processes pick up newly applied documents"
    )
    apply_wait_s: float = Field(
        10.0, ge=0, description="how long a feedback or edit request waits to show its result"
    )

    @property
    def effective_anonymous_role(self) -> str:
        """The anonymous role after the development default is applied."""
        if self.anonymous_role is not None:
            return self.anonymous_role
        local = self.host in ("127.0.0.1", "localhost", "::1")
        if self.environment == "development" and local and not self.api_keys:
            return "contribute"
        return "read"

    @field_validator("kb")
    @classmethod
    def _known_kb(cls, value: str) -> str:
        if value == "sqlite" or value.startswith(("postgresql://", "postgres://")):
            return value
        raise ValueError(f"ROBOBRAIN_KB '{value[:40]}' is not known: use 'sqlite' or "
                         "postgresql://user:password@host:port/database")

    @model_validator(mode="after")
    def _safe_outside_development(self) -> Settings:
        if self.environment == "production":
            if not self.api_keys:
                raise ValueError("environment 'production' needs ROBOBRAIN_API_KEYS")
            if self.anonymous_role == "contribute":
                raise ValueError("environment 'production' refuses anonymous_role 'contribute'")
        return self


@lru_cache(maxsize=1)
def get_settings() -> Settings:
    """The process-wide settings (tests build their own ``Settings`` instead)."""
    return Settings()
