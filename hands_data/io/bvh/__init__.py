"""BVH (Biovision Hierarchy): the reader and the writer.

``read_bvh`` returns a :class:`~hands_data.domain.motion.Motion` in metres; ``write_bvh`` writes
one. ``parser`` reads the file's syntax (the HIERARCHY, the MOTION block) and locates every
error; ``formats`` settles what the file leaves unsaid (length unit, up axis, actor prefix);
``reader`` is the public reader, ``writer`` the writer. ``docs/bvh.md`` is the reference.
"""

from hands_data.io.bvh.formats import UNIT_THRESHOLDS, detect_unit, detect_up_axis
from hands_data.io.bvh.parser import BVH_CHANNELS, BVH_EULER_ORDERS
from hands_data.io.bvh.reader import read_bvh
from hands_data.io.bvh.writer import write_bvh

__all__ = [
    "BVH_CHANNELS",
    "BVH_EULER_ORDERS",
    "UNIT_THRESHOLDS",
    "detect_unit",
    "detect_up_axis",
    "read_bvh",
    "write_bvh",
]
