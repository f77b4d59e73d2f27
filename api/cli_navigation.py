"""``robobrain plan navigation SCENE``: a path among humans with PlanIt affordances;
``robobrain plan scenes DIR``: the chapter's 112 rooms written as scene files;
``robobrain plan labelling``: trajectories published for contributors to label.

    robobrain plan scenes rooms/                  # seed 0's 112 rooms, checked by checksum
    robobrain plan labelling --rooms 4 --per-room 3   # trajectories for contributors to label
    robobrain plan navigation rooms/living_room-003.json
    robobrain plan navigation room.json --start 0.5 0.5 --goal 5 4 --png path.png --json

The planner (planners/navigation, chapter 3 and section 6.7) asks the server for the
affordance of every activity in the scene with RQL, plans on the planning affordance map,
writes the path over the heatmap as a PNG and posts the outcome as feedback on the
parameters used. A bad scene file or a start / goal not in free space exits 2; no
affordances in the graph exits 4; an unreachable server or unusable parameters exit 1.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer

from api.cli_plan import plan_app
from api.client import RoboBrainClient, RoboBrainError


def register(app: typer.Typer) -> None:
    """The command hangs under ``robobrain plan`` (api/cli_plan.py registers the group)."""
    plan_app.command("navigation")(navigation)
    plan_app.command("scenes")(scenes)
    plan_app.command("labelling")(labelling)


def labelling(
    ctx: typer.Context,
    rooms: Annotated[int, typer.Option(help="how many rooms (half bedrooms)")] = 4,
    per_room: Annotated[int, typer.Option(help="trajectories to label per room")] = 3,
    seed: Annotated[int, typer.Option(help="the rooms' and trajectories' seed")] = 0,
    server: Annotated[str | None, typer.Option(help="publish to this RoboBrain server "
                                                    "[default: the local KB]")] = None,
    api_key: Annotated[str | None, typer.Option(help="API key for --server (contribute)")
                       ] = None,
) -> None:
    """Publish PlanIt trajectories for contributors to label (their images in the media
    store, listed by GET /labels/tasks and the web app's Label page)."""
    from api.cli import EXIT_FAILURE, open_engine, out, settings_of
    from api.cli_output import error
    from ingest.publish import PublishError
    from learners.planit.labelling import labelling_publication
    from learners.publish import ClientSink, KBSink, publish
    from planners.navigation.scene import SceneError, make_dataset

    try:
        pub = labelling_publication(make_dataset(rooms, seed), per_room, seed=seed)
    except (SceneError, ValueError) as exc:
        error(exc)
        raise typer.Exit(2) from None
    try:
        if server:
            with RoboBrainClient(server, api_key) as rb:
                done = publish(pub, ClientSink(rb))
        else:
            from engine.media import open_media

            engine = open_engine(ctx)
            try:
                done = publish(pub, KBSink(engine, open_media(settings_of(ctx))))
            finally:
                engine.close()
    except (PublishError, RoboBrainError) as exc:  # PublishError: ProducerError's base
        error(exc)
        raise typer.Exit(EXIT_FAILURE) from None
    out.print(f"published {len(done.handles)} trajectories to label ({done.status}, feed "
              f"{done.feed_id}); contributors label them at /ui/ (Label) or POST /labels")


def scenes(
    directory: Annotated[Path, typer.Argument(help="where to write the scene files")],
    rooms: Annotated[int, typer.Option(help="how many rooms (half bedrooms)")] = 112,
    seed: Annotated[int, typer.Option(help="the data set's seed")] = 0,
) -> None:
    """Write ROOMS generated rooms as scene files (deterministic under SEED; seed 0's 112 are
    checked against the committed checksums)."""
    from api.cli import out
    from api.cli_output import error
    from planners.navigation.scene import SceneError, check_manifest, make_dataset, save_dataset

    try:
        paths = save_dataset(make_dataset(rooms, seed), directory)
        checked = check_manifest(directory) if (rooms, seed) == (112, 0) else 0
    except (SceneError, OSError) as exc:
        error(exc)
        raise typer.Exit(2) from None
    note = f", {checked} checksums match" if checked else ""
    out.print(f"wrote {len(paths)} scene files (seed {seed}) to {directory}{note}")


def navigation(
    scene_file: Annotated[Path, typer.Argument(help="a scene file (docs/planit.md)")],
    start: Annotated[tuple[float, float] | None, typer.Option(
        help="start x y in metres [default: the free cell nearest the left wall's middle]")] = None,
    goal: Annotated[tuple[float, float] | None, typer.Option(
        help="goal x y in metres [default: the free cell nearest the right wall's middle]")] = None,
    server: Annotated[str, typer.Option(help="RoboBrain server URL")] = "http://127.0.0.1:8000",
    api_key: Annotated[str | None, typer.Option(help="API key (contribute role to post "
                                                     "feedback)")] = None,
    png: Annotated[Path | None, typer.Option(help="where to write the path over the heatmap "
                                                  "[default: nav-SCENE.png]")] = None,
    execute: Annotated[bool, typer.Option(help="check the path and post the outcome as "
                                               "feedback")] = True,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """A path through SCENE that avoids the humans' activities, by affordances from RoboBrain."""
    from api.cli import EXIT_FAILURE, EXIT_NOT_FOUND, out
    from api.cli_output import error
    from planners.navigation.planner import (
        MissingKnowledge,
        NavigationPlanner,
        PlannerError,
        render,
    )
    from planners.navigation.scene import SceneError, load_scene

    try:
        scene = load_scene(scene_file)
    except SceneError as exc:
        error(exc)
        raise typer.Exit(2) from None
    a = start or (0.4, scene.height / 2)
    b = goal or (scene.width - 0.4, scene.height / 2)
    try:
        with RoboBrainClient(server, api_key) as rb:
            planner = NavigationPlanner(rb)
            try:
                # a default end may fall on furniture: it moves to the nearest free cell
                result = planner.plan(scene, a, b, snap_m=None if start and goal else 2.0)
            except MissingKnowledge:
                raise
            except PlannerError as exc:
                if "free space" in str(exc):
                    error(exc)
                    raise typer.Exit(2) from None
                raise
            if execute:
                planner.act(result)
    except MissingKnowledge as exc:
        error(exc)
        raise typer.Exit(EXIT_NOT_FOUND) from None
    except (PlannerError, RoboBrainError) as exc:
        error(exc)
        raise typer.Exit(EXIT_FAILURE) from None
    picture = png or Path(f"nav-{scene.name}.png")
    render(result, picture)
    summary = {**result.to_dict(), "png": str(picture)}
    if as_json:
        sys.stdout.write(json.dumps(summary) + "\n")
        return
    out.print(f"[bold]{scene.name}[/] ({scene.kind}): activities "
              f"{', '.join(scene.activity_kinds()) or 'none'}")
    for kind, handle in result.used.items():
        out.print(f"  {kind}: {handle}")
    if result.missing:
        out.print(f"[yellow]no affordance in RoboBrain for:[/] {', '.join(result.missing)}")
    out.print(f"path of {summary['length_m']} m, cost {summary['cost']}; picture: {picture}")
    if result.outcome is not None:
        out.print(f"outcome: {result.outcome}")
        for handle, belief in result.feedback.items():
            out.print(f"  feedback {result.outcome} on {handle}: belief now {belief:.3f}")
