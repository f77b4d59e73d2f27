"""The ``label`` KB document: one contributor's bad / neutral / good marks on the segments of
a PlanIt trajectory (chapter 3's labelling site), validated here and again at the builder.

A label is self-contained: with the trajectory's handle it carries the scene file and the
waypoints the contributor saw, so a learner reads labels from the KB alone, and what a label
means never depends on the graph as it is later. ``POST /labels`` fills those from the
trajectory's node; a script writing the KB must do the same.
"""

from __future__ import annotations

import math
from typing import Any, Literal

from pydantic import BaseModel, ConfigDict, Field, field_validator, model_validator

__all__ = ["KIND", "LABELS", "SCENE_FORMAT", "TrajectoryLabel"]

KIND = "label"
LABELS = ("bad", "neutral", "good")
#: The scene file format a label carries (planners.navigation.scene).
SCENE_FORMAT = "robobrain.planit.scene/1"
MAX_POINTS = 2000


class TrajectoryLabel(BaseModel):
    """A contributor's labels of a trajectory's segments (``segments[i]`` gets ``labels[i]``)."""

    model_config = ConfigDict(extra="forbid")

    trajectory: str = Field(min_length=1, max_length=300,
                            description="the Trajectory node's handle")
    contributor: str = Field(min_length=1, max_length=200, description="who labelled it")
    labels: list[Literal["bad", "neutral", "good"]] = Field(
        min_length=1, max_length=50, description="one label per segment, in order")
    segments: list[tuple[int, int]] = Field(
        min_length=1, max_length=50, description="[start, end) waypoint index ranges")
    points: list[tuple[float, float]] = Field(
        min_length=2, max_length=MAX_POINTS, description="the trajectory's waypoints (m)")
    scene: dict[str, Any] = Field(description="the scene file the trajectory is in")

    @field_validator("points")
    @classmethod
    def _finite(cls, v: list[tuple[float, float]]) -> list[tuple[float, float]]:
        for i, (x, y) in enumerate(v):
            if not (math.isfinite(x) and math.isfinite(y)):
                raise ValueError(f"point {i} is not finite: {[x, y]}")
        return v

    @field_validator("scene")
    @classmethod
    def _scene(cls, v: dict[str, Any]) -> dict[str, Any]:
        if v.get("format") != SCENE_FORMAT or not isinstance(v.get("name"), str):
            raise ValueError(f"must be a scene file object with format '{SCENE_FORMAT}' and a "
                             "name (planners.navigation.scene.Scene.to_dict())")
        return v

    @model_validator(mode="after")
    def _aligned(self) -> TrajectoryLabel:
        if len(self.labels) != len(self.segments):
            raise ValueError(f"{len(self.labels)} labels for {len(self.segments)} segments: "
                             "give one label per segment")
        end = 0
        for i, (a, b) in enumerate(self.segments):
            if not (a == end and a < b <= len(self.points)):
                raise ValueError(f"segment {i} [{a}, {b}) must start where the previous one "
                                 f"ended ({end}) and end after it, within the "
                                 f"{len(self.points)} points")
            end = b
        return self
