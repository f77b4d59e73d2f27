"""docker-compose.yml and Dockerfile checks (Docker itself does not run on the build machines).

The compose file is interpolated the way ``docker compose`` does (``${VAR}``, ``${VAR:-default}``,
``${VAR:?error}``, ``$$``) with test values, then checked: every ROBOBRAIN_ variable is a known
setting that validates, service names / ports / volumes / credentials agree with each other, the
start order is guarded by health checks, and the image installs what ``make setup`` installs.
"""

from __future__ import annotations

import os
import re
import shlex
import subprocess
import sys
from pathlib import Path
from typing import Any
from urllib.parse import urlsplit

import pytest
import yaml

from engine.media import open_media, parse_s3_url
from engine.media_s3 import S3MediaStore
from engine.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
COMPOSE = ROOT / "docker-compose.yml"
DOCKERFILE = ROOT / "Dockerfile"
SECRETS = {
    "NEO4J_PASSWORD": "neo4j-test-pw",
    "MINIO_ROOT_PASSWORD": "minio-test-pw",
    "API_KEYS": '{"test-admin-key": "admin"}',
    "POSTGRES_PASSWORD": "pg-test-pw",
}
APP_SERVICES = ("api", "worker")
_VAR = re.compile(r"\$\$|\$\{(?P<name>[A-Za-z_][A-Za-z0-9_]*)(?:(?P<op>:?[-?])(?P<arg>[^}]*))?\}")


def interpolate(text: str, env: dict[str, str]) -> str:
    """Compose-style variable substitution (the subset the file uses)."""

    def sub(m: re.Match[str]) -> str:
        if m.group(0) == "$$":
            return "$"
        name, op, arg = m.group("name"), m.group("op"), m.group("arg")
        value = env.get(name)
        if op and op.endswith("?") and not value:
            raise LookupError(f"{name}: {arg}")
        if op and op.endswith("-") and not value:
            return arg
        return value or ""

    return _VAR.sub(sub, text)


def _interpolate_tree(node: Any, env: dict[str, str]) -> Any:
    if isinstance(node, str):
        return interpolate(node, env)
    if isinstance(node, list):
        return [_interpolate_tree(v, env) for v in node]
    if isinstance(node, dict):
        return {k: _interpolate_tree(v, env) for k, v in node.items()}
    return node


def load_compose(env: dict[str, str] | None = None) -> dict[str, Any]:
    """Parse, then interpolate the values, in the order docker compose does."""
    return _interpolate_tree(yaml.safe_load(COMPOSE.read_text()), SECRETS if env is None else env)


@pytest.fixture(scope="module")
def compose() -> dict[str, Any]:
    return load_compose()


def env_of(service: dict[str, Any]) -> dict[str, str]:
    env = service.get("environment") or {}
    if isinstance(env, list):
        env = dict(item.split("=", 1) for item in env)
    return {k: str(v) for k, v in env.items()}


def robobrain_settings(service: dict[str, Any]) -> Settings:
    """The Settings a service's container builds: read from exactly its environment
    (plus the Dockerfile's ENV), the way ``Settings()`` reads it there."""
    env = dockerfile_env() | env_of(service)
    saved = dict(os.environ)
    try:
        os.environ.clear()
        os.environ.update(env)
        return Settings()
    finally:
        os.environ.clear()
        os.environ.update(saved)


def container_ports(service: dict[str, Any]) -> set[int]:
    return {int(str(p).rsplit(":", 1)[-1].split("/")[0]) for p in service.get("ports", [])}


def host_ports(service: dict[str, Any]) -> list[tuple[str, int]]:
    out = []
    for p in service.get("ports", []):
        parts = str(p).split(":")
        host_ip = parts[0] if len(parts) == 3 else "0.0.0.0"
        out.append((host_ip, int(parts[-2])))
    return out


def named_volumes(service: dict[str, Any]) -> dict[str, str]:
    """Named volume -> mount target (bind mounts, starting with . or /, are skipped)."""
    out = {}
    for v in service.get("volumes", []):
        source, target = str(v).split(":")[:2]
        if not source.startswith((".", "/", "~")):
            out[source] = target
    return out


def dockerfile_env() -> dict[str, str]:
    """``ENV`` of the Dockerfile (``KEY=value`` forms)."""
    out: dict[str, str] = {}
    for op, rest in dockerfile_instructions():
        if op == "ENV":
            out |= dict(w.split("=", 1) for w in shlex.split(rest))
    return out


def makefile_apt_pkgs() -> set[str]:
    m = re.search(r"^APT_PKGS\s*:?=\s*(.*)$", (ROOT / "Makefile").read_text(), re.M)
    assert m, "Makefile defines no APT_PKGS"
    return set(m.group(1).split())


# --------------------------------------------------------------------------- compose


def test_secrets_are_required_not_defaulted() -> None:
    text = COMPOSE.read_text()
    for name in SECRETS:
        uses = re.findall(r"\$\{" + name + r"(:?[-?])?", text)
        assert uses, f"{name} is not used"
        assert all(op == ":?" for op in uses), f"{name} must be ${{{name}:?...}} everywhere"
    for name in SECRETS:
        with pytest.raises(LookupError, match=name):
            load_compose({k: v for k, v in SECRETS.items() if k != name})
    example = (ROOT / ".env.example").read_text()
    for name in set(re.findall(r"\$\{([A-Z0-9_]+)", text)):
        assert re.search(rf"^#?\s*{name}=", example, re.M), f".env.example lacks {name}"
    assert ".env" in (ROOT / ".dockerignore").read_text().split()


def test_services_present(compose: dict[str, Any]) -> None:
    services = compose["services"]
    assert set(services) >= {"postgres", "neo4j", "minio", "minio-init", "proxy", *APP_SERVICES}
    assert services["postgres"]["image"].startswith("postgres:")
    assert services["proxy"]["image"].startswith("nginx:")
    assert services["neo4j"]["image"].startswith("neo4j:5")
    assert services["minio"]["image"].startswith("minio/minio:")
    assert services["minio-init"]["image"].startswith("minio/mc:")


def test_robobrain_variables_are_known_settings(compose: dict[str, Any]) -> None:
    known = {f"ROBOBRAIN_{name.upper()}" for name in Settings.model_fields}
    seen = 0
    for name, service in compose["services"].items():
        for var in env_of(service):
            if var.startswith("ROBOBRAIN_"):
                seen += 1
                assert var in known, f"{name}: {var} is not a Settings field"
    assert seen
    for name in APP_SERVICES:
        settings = robobrain_settings(compose["services"][name])  # and they validate
        assert settings.environment == "production"
        assert settings.api_keys == {"test-admin-key": "admin"}
        assert settings.builder_mode == "external", "the worker service applies the queue"


def test_dockerfile_env_are_known_settings() -> None:
    known = {f"ROBOBRAIN_{name.upper()}" for name in Settings.model_fields}
    env = dockerfile_env()
    assert env["ROBOBRAIN_DATA_DIR"] == "/data"
    for var in env:
        if var.startswith("ROBOBRAIN_"):
            assert var in known, f"Dockerfile: {var} is not a Settings field"


def test_app_services(compose: dict[str, Any]) -> None:
    services = compose["services"]
    api, worker = services["api"], services["worker"]
    assert api["command"] == ["robobrain", "serve", "--host", "0.0.0.0"]
    assert worker["command"] == ["robobrain", "worker", "--forever", "--wait"]
    for svc in (api, worker):  # two of each: compose's own scaling, no home-made balancer
        assert svc["deploy"]["replicas"] == 2
    for svc in (api, worker):
        assert svc["build"] == "." and (ROOT / "Dockerfile").is_file()
        assert svc["image"] == api["image"]
        settings = robobrain_settings(svc)
        mounts = named_volumes(svc)
        assert str(settings.data_dir) in mounts.values(), "data_dir must be on a volume"
    data = {v for v, t in named_volumes(api).items() if t == str(robobrain_settings(api).data_dir)}
    assert data == {
        v for v, t in named_volumes(worker).items() if t == str(robobrain_settings(worker).data_dir)
    }, "API and worker share the per-host books (definitions, golden holds)"
    api_only = {"ROBOBRAIN_HOST": "", "ROBOBRAIN_PORT": "", "FORWARDED_ALLOW_IPS": ""}
    assert env_of(api) | api_only == env_of(worker) | api_only
    assert robobrain_settings(api).host == "0.0.0.0"


def test_kb_points_at_postgres(compose: dict[str, Any]) -> None:
    """Every replica and worker shares one PostgreSQL KB, with the server's own credentials."""
    services = compose["services"]
    postgres = env_of(services["postgres"])
    assert postgres["POSTGRES_PASSWORD"] == SECRETS["POSTGRES_PASSWORD"]
    assert "ports" not in services["postgres"], "the KB is reached on the compose network only"
    for name in APP_SERVICES:
        url = urlsplit(robobrain_settings(services[name]).kb)
        assert url.scheme == "postgresql" and (url.hostname, url.port) == ("postgres", 5432)
        assert (url.username, url.password) == (postgres["POSTGRES_USER"],
                                                postgres["POSTGRES_PASSWORD"])
        assert url.path.strip("/") == postgres["POSTGRES_DB"]
        assert services[name]["depends_on"]["postgres"]["condition"] == "service_healthy"


def test_the_proxy_spreads_requests_over_the_api_replicas(compose: dict[str, Any]) -> None:
    services = compose["services"]
    proxy, api = services["proxy"], services["api"]
    port = robobrain_settings(api).port
    (mount,) = [v for v in proxy["volumes"] if str(v).startswith("./")]
    source, target = mount.split(":")[:2]
    conf = (ROOT / source).read_text()
    assert target == "/etc/nginx/conf.d/default.conf"
    assert f"listen {port};" in conf and f"http://api:{port}" in conf
    assert "resolver 127.0.0.11" in conf, "re-resolve api: every replica, and restarted ones"
    assert proxy["depends_on"]["api"]["condition"] == "service_healthy"
    assert host_ports(proxy) == [("0.0.0.0", port)]


def test_graph_points_at_neo4j(compose: dict[str, Any]) -> None:
    services = compose["services"]
    neo4j = services["neo4j"]
    user, password = env_of(neo4j)["NEO4J_AUTH"].split("/", 1)
    assert password == SECRETS["NEO4J_PASSWORD"]
    for name in APP_SERVICES:
        settings = robobrain_settings(services[name])
        url = urlsplit(settings.graph)
        assert url.scheme == "bolt"
        assert url.hostname == "neo4j" and url.port in container_ports(neo4j)
        credentials = (url.username or settings.graph_user, url.password or settings.graph_password)
        assert credentials == (user, password)
        assert (url.path.strip("/") or settings.graph_database) == "neo4j"


def test_media_points_at_minio(compose: dict[str, Any]) -> None:
    services = compose["services"]
    minio, init = services["minio"], services["minio-init"]
    root = env_of(minio)
    init_script = (
        " ".join(init["command"]) if isinstance(init["command"], list) else init["command"]
    )
    for name in APP_SERVICES:
        settings = robobrain_settings(services[name])
        bucket, prefix = parse_s3_url(settings.media)
        assert prefix
        endpoint = urlsplit(settings.s3_endpoint_url)
        assert endpoint.hostname == "minio" and endpoint.port in container_ports(minio)
        assert f"--address :{endpoint.port}" in " ".join(minio["command"])
        assert (settings.s3_access_key_id, settings.s3_secret_access_key) == (
            root["MINIO_ROOT_USER"],
            root["MINIO_ROOT_PASSWORD"],
        )
        public = urlsplit(settings.s3_public_endpoint_url)
        assert public.port in {port for _, port in host_ports(minio)}, "presigned URLs unreachable"
        store = open_media(settings)  # builds clients only; no request is made
        assert isinstance(store, S3MediaStore)
        assert (store.bucket, store.prefix) == (bucket, prefix)
        assert store.client.meta.endpoint_url == settings.s3_endpoint_url
        assert store.presign_client.meta.endpoint_url == settings.s3_public_endpoint_url
        created = re.search(
            rf"mc mb --ignore-existing local/{re.escape(bucket)}(\s|$)", init_script
        )
        assert created, f"minio-init does not create the bucket {bucket!r}"
        assert f"mc alias set local {settings.s3_endpoint_url} " in init_script
    assert env_of(init)["MINIO_ROOT_PASSWORD"] == root["MINIO_ROOT_PASSWORD"]


def test_ports_consistent(compose: dict[str, Any]) -> None:
    services = compose["services"]
    api = services["api"]
    port = robobrain_settings(api).port
    assert "ports" not in api and api["expose"] == [str(port)], "replicas: the proxy publishes"
    assert f"127.0.0.1:{port}/" in " ".join(api["healthcheck"]["test"])
    published = [hp for svc in services.values() for hp in host_ports(svc)]
    assert len({p for _, p in published}) == len(published), "a host port is published twice"
    assert ("127.0.0.1", 7687) in host_ports(services["neo4j"])  # Bolt stays local


def test_volumes_declared_and_used(compose: dict[str, Any]) -> None:
    declared = set(compose.get("volumes") or {})
    used = {v for svc in compose["services"].values() for v in named_volumes(svc)}
    assert used == declared, f"undeclared: {used - declared}, unused: {declared - used}"
    assert named_volumes(compose["services"]["neo4j"]).get("neo4j-data") == "/data"
    assert named_volumes(compose["services"]["minio"]).get("minio-data") == "/data"
    assert "/data" in compose["services"]["minio"]["command"]


def test_start_order_and_healthchecks(compose: dict[str, Any]) -> None:
    services = compose["services"]
    for name in ("postgres", "neo4j", "minio", "api", "proxy"):
        check = services[name].get("healthcheck")
        assert check and check["test"][0] in ("CMD", "CMD-SHELL"), f"{name}: no healthcheck"
    assert SECRETS["NEO4J_PASSWORD"] in services["neo4j"]["healthcheck"]["test"]
    for name, svc in services.items():
        for dep, cond in (svc.get("depends_on") or {}).items():
            assert dep in services, f"{name} depends on unknown {dep}"
            if cond["condition"] == "service_healthy":
                assert "healthcheck" in services[dep], f"{name} waits for {dep}'s health"
    for name in APP_SERVICES:
        deps = services[name]["depends_on"]
        assert deps["neo4j"]["condition"] == "service_healthy"
        assert deps["minio-init"]["condition"] == "service_completed_successfully"
    assert services["minio-init"]["depends_on"]["minio"]["condition"] == "service_healthy"
    assert services["minio-init"]["restart"] == "no"


# --------------------------------------------------------------------------- Dockerfile


def dockerfile_instructions() -> list[tuple[str, str]]:
    text = re.sub(r"\\\n", " ", DOCKERFILE.read_text())
    out = []
    for line in text.splitlines():
        line = line.strip()
        if line and not line.startswith("#"):
            op, _, rest = line.partition(" ")
            out.append((op.upper(), rest.strip()))
    return out


def test_dockerfile_installs_makefile_apt_packages() -> None:
    steps = dockerfile_instructions()
    args = {
        name: " ".join(shlex.split(value)).split()
        for op, a in steps
        if op == "ARG" and "=" in a
        for name, value in [a.split("=", 1)]
    }
    installed: set[str] = set()
    for op, rest in steps:
        if op == "RUN" and "apt-get install" in rest:
            for cmd in rest.split("&&"):
                words = shlex.split(cmd)
                if "install" in words and "apt-get" in " ".join(words):
                    for w in words[words.index("install") + 1 :]:
                        if w.startswith("-"):
                            continue
                        if w.startswith("$"):
                            installed |= set(args[w.strip("${}")])
                        else:
                            installed.add(w)
    assert installed == makefile_apt_pkgs(), "Dockerfile and Makefile APT_PKGS differ"


def test_dockerfile_installs_the_project() -> None:
    steps = dockerfile_instructions()
    base = [rest for op, rest in steps if op == "FROM"][-1]  # the final stage
    py = re.search(r"^PY\s*\?=\s*python(\d+\.\d+)", (ROOT / "Makefile").read_text(), re.M)
    assert py and base.startswith(f"python:{py.group(1)}"), "base image Python != Makefile PY"
    copies = [rest.split() for op, rest in steps if op == "COPY"]
    src = next((c[1] for c in copies if c[0] == "."), None)
    assert src, "the project is not copied into the image"
    assert any(
        op == "RUN" and re.search(rf"pip install (\S+ )*{re.escape(src)}(\s|$)", rest)
        for op, rest in steps
    ), "no `pip install` of the project"
    assert ("CMD", '["robobrain", "serve", "--host", "0.0.0.0"]') in steps
    assert any(op == "USER" and rest != "root" for op, rest in steps), "runs as root"
    ignored = (ROOT / ".dockerignore").read_text().split()
    assert {".venv", ".git", "data"} <= set(ignored)


def test_dockerfile_builds_the_web_bundle() -> None:
    """The image serves the visualizer: its bundle is built as ``make setup`` builds it."""
    if not (ROOT / "ui" / "package.json").exists():
        pytest.skip("no ui/ package")
    steps = dockerfile_instructions()
    runs = " ".join(rest for op, rest in steps if op == "RUN")
    assert "npm ci" in runs and "node build.mjs" in runs
    assert "COPY ui/package.json ui/package-lock.json ./" in {f"{op} {r}" for op, r in steps}
    assert ("COPY", "--from=ui /src/api/static/vendor /src/api/static/vendor") in steps
    ignored = set((ROOT / ".dockerignore").read_text().split())
    assert {"**/node_modules", "api/static/vendor"} <= ignored


def test_deploy_doc_covers_the_compose_file(compose: dict[str, Any]) -> None:
    """docs/deploy.md names every service, every ROBOBRAIN_ variable and every .env input."""
    doc = (ROOT / "docs" / "deploy.md").read_text()
    for name, svc in compose["services"].items():
        assert f"`{name}`" in doc, f"docs/deploy.md does not describe service {name}"
        for var in env_of(svc):
            if var.startswith("ROBOBRAIN_"):
                assert var in doc, f"docs/deploy.md does not mention {var}"
    for name in set(re.findall(r"\$\{([A-Z0-9_]+)", COMPOSE.read_text())):
        assert name in doc, f"docs/deploy.md does not mention {name}"
    for volume in compose["volumes"]:
        assert f"`{volume}`" in doc, f"docs/deploy.md does not describe volume {volume}"


def test_compose_file_matches_the_compose_spec() -> None:
    """Validate against the official Compose Specification schema (vendored, offline, in
    check-jsonschema): catches misspelt keys and wrong shapes anywhere in the file."""
    exe = Path(sys.executable).with_name("check-jsonschema")
    result = subprocess.run(
        [str(exe), "--builtin-schema", "vendor.compose-spec", str(COMPOSE)],
        capture_output=True,
        text=True,
        timeout=60,
    )
    assert result.returncode == 0, result.stdout + result.stderr
