"""Docs as tests: every command of the CLI and every setting is documented."""

from __future__ import annotations

import importlib.util
from pathlib import Path

import typer.main

from api.cli import app
from engine.settings import Settings

ROOT = Path(__file__).resolve().parent.parent
README = (ROOT / "README.md").read_text()
DOCS = README + "".join(p.read_text() for p in sorted((ROOT / "docs").glob("*.md")))


def test_every_command_is_in_the_readme() -> None:
    group = typer.main.get_group(app)
    missing = [name for name in group.commands if f"robobrain {name}" not in README]
    assert not missing, f"commands missing from README.md: {missing}"


def test_every_benchmark_is_in_the_readme() -> None:
    """The README's bench block lists every script of bench/ that runs as a command (one
    with a ``__main__`` block; bench/gc_trace.py is a module other benches import)."""
    scripts = [p.name for p in sorted((ROOT / "bench").glob("*.py"))
               if '__name__ == "__main__"' in p.read_text()]
    assert len(scripts) > 30
    missing = [name for name in scripts if f"bench/{name}" not in README]
    assert not missing, f"benchmarks missing from README.md: {missing}"


def test_every_setting_is_documented() -> None:
    missing = [f"ROBOBRAIN_{name.upper()}" for name in Settings.model_fields
               if f"ROBOBRAIN_{name.upper()}" not in DOCS]
    assert not missing, f"settings missing from README.md / docs/: {missing}"


def test_the_readme_settings_table_is_generated_from_settings() -> None:
    """Defaults come from the Settings fields themselves (a default_factory is called), so
    no table shows pydantic's ``PydanticUndefined`` placeholder again."""
    spec = importlib.util.spec_from_file_location("settings_table",
                                                  ROOT / "tools" / "settings_table.py")
    assert spec is not None and spec.loader is not None
    tool = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(tool)
    table = tool.render()
    assert "PydanticUndefined" not in table and "PydanticUndefined" not in DOCS
    assert "`ROBOBRAIN_API_KEYS` | `{}` |" in table and "`ROBOBRAIN_CORS_ORIGINS` | `[]` |" in table
    assert table in README, (
        "README.md's settings table differs from engine/settings.py: run "
        "`.venv/bin/python tools/settings_table.py --write`")


def test_every_setting_has_a_description() -> None:
    assert not [n for n, f in Settings.model_fields.items() if not f.description]
