"""Structural-RNN (dissertation chapter 5): st-graphs as knowledge, a generic builder."""
