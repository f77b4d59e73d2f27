"""``robobrain export``: the offline subgraph (``.rbk``) some RQL programs need, and updates.

    robobrain export --program plan.rql --out robot.rbk          # what plan.rql reads
    robobrain export --program a.rql --program b.rql --param who=Human --out robot.rbk
    robobrain export --program plan.rql --as-of 2026-12-01T00:00Z --out last_week.rbk
    robobrain export --since robot.rbk --out robot.update.rbk    # only what changed since
    robobrain export --apply robot.update.rbk --to robot.rbk     # on the robot, offline
    robobrain query --graph file:robot.rbk -f plan.rql           # answered from the file

Exit codes as the other commands: 3 a program or file rejected, 4 a file not found.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated, Any

import typer


def _live_position(engine: Any) -> int:
    from engine.lease import loaded_position

    return loaded_position(engine) if engine.loaded else engine.kb.last_applied_order()


def _export(settings: Any, programs: list[str], params: dict[str, Any], *,
            as_of: str | None, media: bool) -> Any:
    """The subgraph of ``programs`` on the data dir's graph (``as_of``: as it stood then)."""
    import rql
    from api.cli_output import err
    from api.offline import export_programs
    from api.runtime import open_engine
    from engine.asof import for_settings, iso_time, resolve
    from engine.media import open_media

    store_media = open_media(settings) if media else None
    with err.status("loading graph"):
        engine = open_engine(settings)
    try:
        if as_of is not None:
            at = resolve(engine.kb, as_of)
            past = for_settings(engine.kb, settings, live_snapshot=engine.snapshot_path)
            store, position, t = past.graph(at.position), at.position, at.time
        else:
            store, position = engine.store, _live_position(engine)
            t = engine.kb.applied_at(position)
        return export_programs(store, programs, params=params, position=position,
                               time=iso_time(t), limits=rql.limits_from(None, settings),
                               media=store_media, include_media=media)
    finally:
        engine.close()


def _say(sub: Any, path: Path, size: int, what: str = "exported") -> None:
    from api.cli import err

    n_media = sum(1 for m in sub.media.values() if m.get("included"))
    err.print(f"{what} {len(sub.nodes)} nodes, {len(sub.edges)} edges, {n_media} media "
              f"object(s) at KB position {sub.position} to {path} ({size:,} bytes)",
              markup=False, highlight=False)


def register(app: typer.Typer) -> None:
    @app.command()
    def export(
        ctx: typer.Context,
        program: Annotated[list[Path] | None, typer.Option(
            "--program", "-f", help="an RQL program file whose reads are exported; "
            "repeatable")] = None,
        param: Annotated[list[str] | None, typer.Option(
            "--param", "-p", help="bind $name for the programs: --param name=value")] = None,
        out_path: Annotated[Path | None, typer.Option(
            "--out", "-o", help="the file to write [default: robot.rbk, or NAME.update.rbk "
            "with --since]")] = None,
        since: Annotated[Path | None, typer.Option(
            help="an export you hold: write only the update since its KB position (its "
            "programs and params)")] = None,
        apply: Annotated[Path | None, typer.Option(
            help="an update to apply (offline) to the export named by --to")] = None,
        to: Annotated[Path | None, typer.Option(help="the export --apply updates in place")
                      ] = None,
        as_of: Annotated[str | None, typer.Option(
            "--as-of", help="export the graph as it stood at this KB position or ISO 8601 "
            "time")] = None,
        media: Annotated[bool, typer.Option(help="include the media objects the nodes "
                                            "reference (--no-media: keys only)")] = True,
    ) -> None:
        """Write the part of the graph some RQL programs read to one file, for robots
        without a network (docs/asof.md); or an update of such a file, or apply one."""
        from api.cli import EXIT_INVALID, EXIT_NOT_FOUND, settings_of
        from api.cli_output import error
        from api.cli_query import _fail, parse_params
        from engine import export as ex
        from engine.asof import AsOfError
        from rql.errors import RQLError

        settings = settings_of(ctx)
        modes = sum(x is not None for x in (program or None, since, apply))
        if modes != 1:
            error("give one of --program FILE (an export), --since FILE (an update) or "
                  "--apply UPDATE --to FILE")
            raise typer.Exit(2)
        for p in [*(program or []), since, apply, to]:
            if p is not None and not p.exists():
                error(f"no such file: {p}")
                raise typer.Exit(EXIT_NOT_FOUND)
        try:
            if apply is not None:
                if to is None:
                    error("--apply UPDATE needs --to FILE, the export it updates")
                    raise typer.Exit(2)
                delta = ex.read_delta(apply.read_bytes(), str(apply))
                new = ex.apply_delta(ex.read_file(to), delta)
                data = ex.write(new)
                ex.save(data, to)
                _say(new, to, len(data), f"updated ({delta.changes} changes):")
                return
            if since is not None:
                old = ex.read_file(since)
                texts = [p["program"] for p in old.programs]
                bound = old.programs[0]["params"] if old.programs else {}
                fresh = _export(settings, texts, bound, as_of=as_of, media=media)
                update = ex.diff(old, fresh)
                target = out_path or since.with_name(since.stem + ".update.rbk")
                data = update.to_bytes()
                ex.save(data, target)
                _say(fresh, target, len(data),
                     f"update ({update.changes} changes from position {old.position}):")
                return
            texts = [p.read_text(encoding="utf-8") for p in program or []]
            sub = _export(settings, texts, parse_params(param), as_of=as_of, media=media)
            target = out_path or Path("robot.rbk")
            data = ex.write(sub)
            ex.save(data, target)
            _say(sub, target, len(data))
        except RQLError as exc:
            raise _fail(exc) from None
        except (ex.ExportError, AsOfError) as exc:
            error(str(exc))
            raise typer.Exit(EXIT_INVALID) from None
