"""The affordance model PlanIt learns (eqs. 3.1-3.5), defined in planners/navigation/affordance.py.

The equations sit with the planner, which uses them on published parameters without
importing a learner (docs/learners.md); the learner imports them from there.
"""

from __future__ import annotations

from planners.navigation.affordance import (
    THETA_FIELDS,
    Affordance,
    AffordanceModel,
    activity_features,
    beta_pdf,
    canonical_heatmap,
    vonmises_pdf,
)

__all__ = ["THETA_FIELDS", "Affordance", "AffordanceModel", "activity_features", "beta_pdf",
           "canonical_heatmap", "vonmises_pdf"]
