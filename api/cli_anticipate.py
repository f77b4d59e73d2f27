"""``robobrain anticipate FILE``: stream driving events through the published F-RNN-EL.

    robobrain learn frnn_el --publish          # train and publish (a new version)
    robobrain anticipate events.npz            # newest published model, step by step
    robobrain anticipate events.npz --pick believed

The model is fetched through RQL (``driver -HasParameters-> frnn_el.driver@<hash>``, the
newest by ``trained_at`` or the most believed by ``rank``) and its weights from the media
store; FILE is an npz with ``features`` (N, T, D) like the Brain4Cars files. Each event is
fed one 0.8 s step at a time (Algorithm 3), printing the predicted maneuver and the
time-to-maneuver when the model commits. No published model exits 4; a bad file exits 3.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path
from typing import Annotated, Any

import numpy as np
import typer

PICKS = {
    "newest": "take 1 (reverse (sort_by 'trained_at' (fetch ({handle: 'driver'}) -> "
              "['HasParameters'] -> (v:Parameters {learner: 'frnn_el'}))))",
    "believed": "take 1 (rank (fetch ({handle: 'driver'}) -> ['HasParameters'] -> "
                "(v:Parameters {learner: 'frnn_el'})))",
}


def register(app: typer.Typer) -> None:
    from api.cli import EXIT_INVALID, EXIT_NOT_FOUND, open_engine, out
    from api.cli_output import error

    @app.command()
    def anticipate(
        ctx: typer.Context,
        file: Annotated[Path, typer.Argument(help="npz with features (N, T, D)")],
        pick: Annotated[str, typer.Option(help="'newest' or 'believed' published model")]
        = "newest",
        as_json: Annotated[bool, typer.Option("--json", help="one JSON object per event")]
        = False,
    ) -> None:
        """Anticipate maneuvers in FILE, step by step, with the published F-RNN-EL."""
        import rql
        from engine.media import open_media
        from learners.anticipation.evaluate import WINDOW_S
        from learners.anticipation.models import StreamState
        from learners.anticipation.producer import predictor_from
        from learners.publish import load_npz

        if pick not in PICKS:
            error(f"--pick must be 'newest' or 'believed', got {pick!r}")
            raise typer.Exit(EXIT_INVALID)
        X = _features(file)
        if X is None:
            raise typer.Exit(EXIT_INVALID)
        engine = open_engine(ctx)
        try:
            found = rql.execute(engine.store, PICKS[pick])["result"]
            if not found:
                error("no published frnn_el model in this KB (publish one with: robobrain "
                      "learn frnn_el --publish)")
                raise typer.Exit(EXIT_NOT_FOUND)
            node: dict[str, Any] = found[0]
            props = node["props"]
            with open_media(engine.settings).open(props["media_key"]) as f:
                net = predictor_from(props, load_npz(f.read()))
        finally:
            engine.close()
        if X.shape[2] != int(props["dims"]):
            error(f"{file}: features have {X.shape[2]} columns, the model {node['handle']} "
                  f"expects {props['dims']}")
            raise typer.Exit(EXIT_INVALID)
        classes, p_th, step_s = props["classes"], float(props["p_th"]), float(props["step_s"])
        if not as_json:
            out.print(f"model {node['handle']} (p_th {p_th:.2f}), {X.shape[0]} events")
        for i, event in enumerate(X):
            stream, said = StreamState(), None
            for t, x_t in enumerate(event):
                p = net.step(x_t, stream)
                k = int(p.argmax())
                if k != 0 and p[k] > p_th:
                    said = (classes[k], round(WINDOW_S - step_s * (t + 1), 2), float(p[k]))
                    break
            if as_json:
                sys.stdout.write(json.dumps({"event": i, "maneuver": said[0] if said else
                                             classes[0], "time_to_maneuver_s": said[1]
                                             if said else None}) + "\n")
            elif said:
                out.print(f"event {i}: {said[0]} in {said[1]:.1f} s (p {said[2]:.2f})")
            else:
                out.print(f"event {i}: no maneuver anticipated ({classes[0]})")

    def _features(file: Path) -> np.ndarray | None:
        try:
            with np.load(file, allow_pickle=False) as z:
                X = np.asarray(z["features"], dtype=np.float32)
        except (OSError, ValueError, KeyError) as exc:
            error(f"{file}: not an npz with a 'features' array ({exc}); expected the "
                  "Brain4Cars layout (N events, T steps, D columns)")
            return None
        if X.ndim != 3 or not np.isfinite(X).all():
            error(f"{file}: 'features' must be a finite (N, T, D) array, got shape {X.shape}")
            return None
        return X
