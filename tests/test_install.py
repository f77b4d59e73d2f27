"""The package as the Dockerfile installs it: ``pip install .`` without the dev extras.

- Every module-level third-party import of the installed packages is installed by the
  runtime dependencies of pyproject.toml (fast; catches an import that only the dev
  extras happen to bring).
- A clean venv (no system site-packages, runtime dependencies only) starts
  ``robobrain serve``, which answers ``/readyz``, ``/ui/``, a feed and an RQL query.
- The lowest networkx and lark that pyproject allows run the store and lexer tests: the
  two libraries whose internals the project once reached into.

The venv tests are slow (a pip install each; pip's cache makes them a minute) and run in
``make test``; they need the package index pip is configured with.
"""

from __future__ import annotations

import ast
import os
import re
import shutil
import subprocess
import sys
import time
import tomllib
from importlib.metadata import PackageNotFoundError, distribution, packages_distributions
from pathlib import Path

import httpx
import pytest
from fixtures_api import free_port

ROOT = Path(__file__).resolve().parent.parent
PYPROJECT = tomllib.loads((ROOT / "pyproject.toml").read_text(encoding="utf-8"))
PACKAGES = ("engine", "rql", "ingest", "planners", "learners", "api")
LOWEST = ("networkx", "lark")


def _name(requirement: str) -> str:
    """The normalized distribution name of a requirement string (``uvicorn[standard]>=1``)."""
    return re.split(r"[\s\[<>=!~;]", requirement, maxsplit=1)[0].lower().replace("_", "-")


def _closure(requirements: list[str]) -> set[str]:
    """The distributions these requirements install (theirs too), from the installed
    metadata: ``starlette`` comes with ``fastapi``. Extras named in a requirement count."""
    todo, seen = list(requirements), set()
    while todo:
        req = todo.pop()
        name = _name(req)
        extras = set(re.findall(r"\[([^\]]*)\]", req.split(";")[0])[0].split(",")) \
            if "[" in req.split(";")[0] else set()
        if name in seen:
            continue
        seen.add(name)
        try:
            deps = distribution(name).requires or []
        except PackageNotFoundError:
            continue
        for dep in deps:
            marker = dep.split(";", 1)[1] if ";" in dep else ""
            wanted = re.findall(r"extra\s*==\s*['\"]([^'\"]+)['\"]", marker)
            if not wanted or set(wanted) & {e.strip() for e in extras}:
                todo.append(dep)
    return seen


RUNTIME = _closure(PYPROJECT["project"]["dependencies"])


def _module_imports(path: Path) -> set[str]:
    """Top-level names imported at module level (not inside functions: those are the
    optional, heavy imports STYLE.md keeps inside the modules that need them)."""
    tree = ast.parse(path.read_text(encoding="utf-8"))
    out: set[str] = set()
    for node in tree.body:
        if isinstance(node, ast.If):  # e.g. `if TYPE_CHECKING:` imports nothing at run time
            continue
        if isinstance(node, ast.Import):
            out |= {a.name.split(".")[0] for a in node.names}
        elif isinstance(node, ast.ImportFrom) and node.level == 0 and node.module:
            out.add(node.module.split(".")[0])
    return out


def test_module_imports_are_runtime_dependencies() -> None:
    dists = packages_distributions()
    missing: dict[str, set[str]] = {}
    for package in PACKAGES:
        for path in sorted((ROOT / package).rglob("*.py")):
            for mod in _module_imports(path):
                if mod in sys.stdlib_module_names or mod in PACKAGES or mod == "__future__":
                    continue
                names = {d.lower().replace("_", "-") for d in dists.get(mod, [mod])}
                if not names & RUNTIME:
                    missing.setdefault(mod, set()).add(str(path.relative_to(ROOT)))
    assert not missing, (
        "imported at module level but not in pyproject's runtime dependencies (pip install . "
        f"gives a package that cannot import them): {missing}; add them to "
        "[project] dependencies, or import them inside the function that needs them")


# -- clean venvs ------------------------------------------------------------------------------


def _copy_project(dest: Path) -> Path:
    """What ``COPY . /src`` gives the Dockerfile's ``pip install /src``: the packages, the
    built visualizer bundle, pyproject, README (a copy: the build writes next to them)."""
    ignore = shutil.ignore_patterns("__pycache__", "*.pyc", "*.egg-info")
    for package in PACKAGES:
        shutil.copytree(ROOT / package, dest / package, ignore=ignore)
    for name in ("pyproject.toml", "README.md"):
        shutil.copy2(ROOT / name, dest / name)
    return dest


def _venv(where: Path, *requirements: str) -> Path:
    """A venv without system site-packages with ``requirements`` pip-installed; its bin/."""
    subprocess.run([sys.executable, "-m", "venv", str(where)], check=True)
    bin_ = where / "bin"
    done = subprocess.run(
        [str(bin_ / "python"), "-m", "pip", "install", "-q", "--disable-pip-version-check",
         *requirements], capture_output=True, text=True, timeout=900)
    assert done.returncode == 0, f"pip install {requirements} failed:\n{done.stderr[-3000:]}"
    return bin_


def _clean_env(**extra: str) -> dict[str, str]:
    """The environment of a fresh shell: no PYTHONPATH, no virtualenv of the test run."""
    keep = ("PATH", "HOME", "LANG", "LC_ALL", "TMPDIR", "PIP_FIND_LINKS", "PIP_INDEX_URL",
            "PIP_EXTRA_INDEX_URL", "PIP_CERT", "PIP_DEFAULT_TIMEOUT")
    return {k: os.environ[k] for k in keep if k in os.environ} | extra


@pytest.mark.slow
def test_runtime_only_install_starts_and_answers(tmp_path: Path) -> None:
    src = _copy_project(tmp_path / "src")
    bin_ = _venv(tmp_path / "venv", str(src))
    shutil.rmtree(src)  # as the Dockerfile does: the service runs from site-packages only
    port = free_port()
    env = _clean_env(ROBOBRAIN_DATA_DIR=str(tmp_path / "data"),
                     ROBOBRAIN_STARTER_KNOWLEDGE="none")
    proc = subprocess.Popen([str(bin_ / "robobrain"), "serve", "--port", str(port)],
                            cwd=tmp_path, env=env, stdout=subprocess.PIPE,
                            stderr=subprocess.STDOUT)
    url = f"http://127.0.0.1:{port}"
    try:
        deadline = time.monotonic() + 90
        while True:
            assert proc.poll() is None, (
                "robobrain serve exited in a runtime-only install:\n"
                + proc.communicate()[0].decode(errors="replace")[-3000:])
            try:
                if httpx.get(f"{url}/readyz", timeout=1).status_code == 200:
                    break
            except httpx.HTTPError:
                pass
            assert time.monotonic() < deadline, "robobrain serve not ready after 90 s"
            time.sleep(0.2)
        ui = httpx.get(f"{url}/ui/", timeout=10)
        assert ui.status_code == 200 and "<html" in ui.text.lower(), ui.text[:300]
        feed = {"source": "install-test", "nodes": [
            {"handle": "human", "name": "Human"}, {"handle": "cup", "name": "cup"}],
            "edges": [{"src": "human", "type": "CanUse", "dst": "cup"}]}
        sent = httpx.post(f"{url}/feeds", json=feed, timeout=10)
        assert sent.status_code == 202, sent.text
        doc_id = sent.json()["id"]
        for _ in range(200):
            if httpx.get(f"{url}/feeds/{doc_id}", timeout=5).json()["status"] == "applied":
                break
            time.sleep(0.1)
        answer = httpx.post(f"{url}/rql", timeout=10, json={
            "program": "fetch ({name: 'Human'}) -> ['CanUse'] -> (v)"})
        assert answer.status_code == 200, answer.text
        assert [v["handle"] for v in answer.json()["result"]] == ["cup"], answer.text
    finally:
        proc.terminate()
        try:
            proc.communicate(timeout=20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.communicate()


def _lowest(name: str) -> str:
    """``name==X`` for pyproject's ``name>=X``."""
    for req in PYPROJECT["project"]["dependencies"]:
        if _name(req) == name:
            found = re.search(r">=\s*([\w.]+)", req)
            assert found, f"pyproject's {req!r} has no lower bound to test"
            return f"{name}=={found.group(1)}"
    raise AssertionError(f"{name} is not a runtime dependency")


@pytest.mark.slow
def test_lowest_networkx_and_lark_pass_the_store_and_lexer_tests(tmp_path: Path) -> None:
    src = _copy_project(tmp_path / "src")
    run_dir = tmp_path / "run"  # the tests only: the packages come from the venv
    shutil.copytree(ROOT / "tests", run_dir / "tests",
                    ignore=shutil.ignore_patterns("__pycache__", ".hypothesis"))
    pins = [_lowest(name) for name in LOWEST]
    bin_ = _venv(tmp_path / "venv", str(src), *pins, "pytest", "hypothesis", "pyyaml")
    got = subprocess.run([str(bin_ / "python"), "-c",
                          "import networkx, lark; print(networkx.__version__, lark.__version__)"],
                         capture_output=True, text=True, env=_clean_env())
    assert got.stdout.split() == [p.split("==")[1] for p in pins], got.stdout + got.stderr
    run = subprocess.run(
        [str(bin_ / "python"), "-m", "pytest", "-q", "--noconftest", "-p", "no:cacheprovider",
         "tests/test_rql_lexer.py", "tests/test_memory_writes.py"],
        cwd=run_dir, capture_output=True, text=True, env=_clean_env(), timeout=600)
    assert run.returncode == 0, f"on {pins}:\n{run.stdout[-4000:]}{run.stderr[-2000:]}"
