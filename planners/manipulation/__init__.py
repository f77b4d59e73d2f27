"""The manipulation world of dissertation chapter 2 in pybullet, its trajectory features, and
a planner that gets its parameters from RoboBrain through RQL (section 6.7)."""

from planners.manipulation.catalog import ATTRIBUTES, CATALOG, TASK_CLASSES, TASKS, attribute_feed
from planners.manipulation.context import Context, Placement, make_context
from planners.manipulation.features import DIM, FEATURE_NAMES, features, split
from planners.manipulation.sampler import Candidate, PlanningError, sample_candidates
from planners.manipulation.world import World, world_for

__all__ = [
    "ATTRIBUTES", "CATALOG", "DIM", "FEATURE_NAMES", "TASKS", "TASK_CLASSES", "Candidate",
    "Context", "Placement", "PlanningError", "World", "attribute_feed", "features",
    "make_context", "sample_candidates", "split", "world_for",
]
