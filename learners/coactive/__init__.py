"""Coactive learning of trajectory preferences (dissertation chapter 2).

``world`` (contexts with phi_O / phi_E), ``users`` (simulated users with hidden s*),
``algorithms`` (TPP, MMP-online, Oracle-SVM, Manual, Geometric), ``session`` (the online
interaction, nDCG, regret), ``producer`` (TPP as a knowledge producer).
"""

from __future__ import annotations

from learners.coactive.algorithms import TPP, Geometric, Manual, MMPOnline, OracleSVM
from learners.coactive.session import evaluate_ranker, ndcg, run_online
from learners.coactive.users import FEEDBACK_KINDS, User, population
from learners.coactive.world import ATTRIBUTES, FEATURE_LAYOUT, Context, SyntheticWorld

__all__ = [
    "ATTRIBUTES", "FEATURE_LAYOUT", "FEEDBACK_KINDS", "TPP", "Context", "Geometric", "MMPOnline",
    "Manual", "OracleSVM", "SyntheticWorld", "User", "evaluate_ranker", "ndcg", "population",
    "run_online",
]
