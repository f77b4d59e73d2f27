"""Maneuver anticipation (dissertation chapter 4) on the real Brain4Cars features.

``data`` (loading, folds, augmentation), ``models`` (Simple-RNN, F-RNN-UL, F-RNN-EL in
torch; imported only when used), ``baselines`` (chance, SVM, random forest, HMMs),
``iohmm`` (IOHMM and AIO-HMM of appendix B, EM in numpy),
``evaluate`` (Algorithm 3, section 4.9.3's metrics), ``experiment`` (nested CV beside the
authors' protocol), ``producer`` (F-RNN-EL published as knowledge). See docs/anticipation.md.
"""

from __future__ import annotations

from learners.anticipation.data import DataError, Dataset, augment, load, stratified_folds
from learners.anticipation.evaluate import anticipate, scores

__all__ = ["DataError", "Dataset", "anticipate", "augment", "load", "scores",
           "stratified_folds"]
