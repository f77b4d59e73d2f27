"""``robobrain plan manipulation``: plan with knowledge from a running RoboBrain server.

    robobrain plan manipulation --object egg --task manipulation
    robobrain plan manipulation --object knife --task human --seed 3 --png knife.png --json
    robobrain plan manipulation --object egg --seed-attributes --no-execute

The planner (planners/manipulation, section 6.7) asks the server for the object's attributes
and trajectory parameters with RQL, samples candidates in the pybullet world, prints the top
three, writes a PNG of the scene with them, executes the best one and posts the outcome as
feedback on the parameters used. An unknown object or task exits 2; no parameters in the
graph exits 4; an unreachable server, unusable parameters (another feature layout, a
truncated answer) or an unplannable scene exits 1.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated

import typer
from rich.table import Table

from api.client import RoboBrainClient, RoboBrainError

plan_app = typer.Typer(help="Plan with knowledge retrieved from RoboBrain (section 6.7).",
                       no_args_is_help=True)


def register(app: typer.Typer) -> None:
    app.add_typer(plan_app, name="plan")


def _default_task(obj: str) -> str:
    from planners.manipulation import TASK_CLASSES, TASKS

    return next((t for t in TASK_CLASSES if obj in TASKS[t].held), "manipulation")


@plan_app.command("manipulation")
def manipulation(
    obj: Annotated[str, typer.Option("--object", help="the object to move, e.g. egg, knife, "
                                                      "glass, mug")] = "egg",
    task: Annotated[str | None, typer.Option(help="task class of Table 2.1: manipulation, "
                                                  "environment or human [default: the first "
                                                  "class that moves the object]")] = None,
    seed: Annotated[int, typer.Option(help="context seed (object placement)")] = 0,
    candidates: Annotated[int, typer.Option(help="candidate trajectories to sample")] = 8,
    server: Annotated[str, typer.Option(help="RoboBrain server URL")] = "http://127.0.0.1:8000",
    api_key: Annotated[str | None, typer.Option(help="API key (contribute role to post "
                                                     "feedback)")] = None,
    png: Annotated[Path | None, typer.Option(help="where to write the scene picture "
                                                  "[default: plan-OBJECT-SEED.png]")] = None,
    execute: Annotated[bool, typer.Option(help="execute the best trajectory in pybullet and "
                                               "post the outcome as feedback")] = True,
    seed_attributes: Annotated[bool, typer.Option(help="first submit the world's object "
                                                       "attributes as a feed")] = False,
    as_json: Annotated[bool, typer.Option("--json", help="print one JSON object")] = False,
) -> None:
    """Top three trajectories for moving OBJECT, ranked by parameters from RoboBrain."""
    from api.cli import EXIT_FAILURE, EXIT_NOT_FOUND, out
    from api.cli_output import error
    from planners.manipulation import (
        CATALOG,
        TASK_CLASSES,
        PlanningError,
        attribute_feed,
        make_context,
    )
    from planners.manipulation.planner import (
        FEATURES_ID,
        ManipulationPlanner,
        MissingKnowledge,
        PlannerError,
    )
    from planners.manipulation.render import render

    if obj not in CATALOG:
        error(f"unknown object '{obj}'; known: {', '.join(sorted(CATALOG))}")
        raise typer.Exit(2)
    task = task or _default_task(obj)
    if task not in TASK_CLASSES:
        error(f"unknown task class '{task}'; use one of "
                  f"{', '.join(TASK_CLASSES)}")
        raise typer.Exit(2)
    if candidates < 3:
        error(f"--candidates must be at least 3 (the top three), got "
                  f"{candidates}")
        raise typer.Exit(2)
    context = make_context(task, seed, held=obj)
    try:
        with RoboBrainClient(server, api_key) as rb:
            if seed_attributes:
                for doc in rb.submit_feed(attribute_feed()):
                    rb.wait_feed(doc)
            planner = ManipulationPlanner(rb, n_candidates=candidates, seed=seed)
            result = planner.plan(context)
            if execute:
                planner.act(result)
    except MissingKnowledge as exc:
        error(exc)
        raise typer.Exit(EXIT_NOT_FOUND) from None
    except (PlannerError, PlanningError, RoboBrainError) as exc:
        error(exc)
        raise typer.Exit(EXIT_FAILURE) from None
    picture = render(context, [r.candidate.joints for r in result.top],
                     png or Path(f"plan-{obj}-{seed}.png"))
    summary = {**result.summary(), "png": str(picture)}
    if as_json:
        sys.stdout.write(json.dumps(summary) + "\n")
        return
    out.print(f"[bold]{context.task}[/] (task class {task}, seed {seed}): moving "
              f"[bold]{obj}[/], attributes from RoboBrain: "
              f"{', '.join(result.knowledge.attributes.get(obj, [])) or 'none'}")
    params = Table("parameters used", "concept", "belief")
    for p in result.knowledge.parameters:
        params.add_row(p.handle, p.concept, f"{p.belief:.3f}")
    out.print(params)
    other = sorted({p.features for p in result.knowledge.parameters} - {FEATURES_ID})
    if other:
        out.print(f"[yellow]note:[/] some parameters were learned on other features "
                  f"({', '.join(other)}), not this world's; their ranking means less here")
    top = Table("rank", "score", "sampled by", title=f"top three of {result.n_candidates} "
                                                       "candidates")
    for r in result.top:
        top.add_row(str(r.rank), f"{r.score:.4f}", r.candidate.method)
    out.print(top)
    t = result.timings
    out.print(f"retrieve {t['retrieve']:.0f} ms, scene {t['scene']:.0f} ms, sample "
              f"{t['sample']:.0f} ms, rank {t['rank']:.0f} ms; picture: {picture}")
    if result.outcome is not None:
        o = result.outcome
        verdict = "[green]success[/]" if o.success else f"[red]failure[/]: {o.reason}"
        out.print(f"executed the top trajectory: {verdict} (max tilt {o.max_tilt_deg:.0f}°)")
        for handle, belief in result.feedback.items():
            out.print(f"  feedback {o.verdict} on {handle}: belief now {belief:.3f}")
