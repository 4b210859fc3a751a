"""Leak-free training windows of a converted dataset, split by participant (``hands-data split``).

>>> from hands_data.split import make_split, open_split, check_split
>>> made = make_split("OUT", "main", materialize=True)          # OUT/splits/main/
>>> sp = open_split(made.path)
>>> b = sp.batch("timing", "train", range(64))                   # b["human"]: (64, T, J, 9)
>>> check_split(sp)                                              # raises SplitLeakageError

numpy and pandas only (no torch). ``docs/split.md`` is the reference for the layout, the
window definitions, the canonical frame and every key of :meth:`Split.batch`.
"""

from hands_data.split.check import check_split
from hands_data.split.features import (
    HUMAN_FEATURES,
    ROT6D_LAYOUT,
    TakeFeatures,
    body_joints,
    canonical_frames,
    canonicalize_human,
    global_rotations,
    resolve_joints,
    take_features,
    to_canonical_points,
    to_canonical_vectors,
    to_world_points,
    to_world_vectors,
)
from hands_data.split.make import MadeSplit, SideArrays, make_split
from hands_data.split.manifest import NormFile, SplitManifest
from hands_data.split.reader import Split, open_folds, open_split
from hands_data.split.schemes import (
    Scheme,
    SideAssignment,
    assign_sides,
    couples_of,
    fold_assignments,
)

__all__ = [
    "HUMAN_FEATURES",
    "ROT6D_LAYOUT",
    "MadeSplit",
    "NormFile",
    "Scheme",
    "SideArrays",
    "SideAssignment",
    "Split",
    "SplitManifest",
    "TakeFeatures",
    "assign_sides",
    "body_joints",
    "canonical_frames",
    "canonicalize_human",
    "check_split",
    "couples_of",
    "fold_assignments",
    "global_rotations",
    "make_split",
    "open_folds",
    "open_split",
    "resolve_joints",
    "take_features",
    "to_canonical_points",
    "to_canonical_vectors",
    "to_world_points",
    "to_world_vectors",
]
