"""Navigation among humans (ch. 3): 2D scenes and a planner using PlanIt affordances."""
