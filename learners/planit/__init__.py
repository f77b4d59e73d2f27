"""PlanIt (ch. 3): planning affordances learned from crowd labels, as a knowledge producer."""
