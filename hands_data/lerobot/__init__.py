"""A converted dataset as a LeRobot v3.0 dataset (``hands-data export-lerobot``).

>>> from hands_data.lerobot import export_lerobot
>>> made = export_lerobot("OUT", "OUT-lerobot", split="main")      # OUT/splits/main
>>> made.info.splits                                               # {"train": "0:104", "test": "104:156"}

One episode per take; ``observation.state`` (the primary's joints and the robot participant's
arm), ``observation.handover_state`` (one-hot), ``action`` (the robot participant's right hand
at the next frame); ``meta/stats.json`` from the split's training episodes only.
numpy, pandas and pyarrow only: LeRobot itself is not needed to write it. ``docs/lerobot.md``
is the reference.
"""

from hands_data.lerobot.export import ROBOT_TYPE, LeRobotExport, export_lerobot
from hands_data.lerobot.format import CODEBASE_VERSION
from hands_data.lerobot.frames import ACTION_KINDS, DEFAULT_STATE, ROBOT_ARM_JOINTS, STATE_PARTS
from hands_data.lerobot.manifest import LeRobotInfo

__all__ = [
    "ACTION_KINDS",
    "CODEBASE_VERSION",
    "DEFAULT_STATE",
    "ROBOT_ARM_JOINTS",
    "ROBOT_TYPE",
    "STATE_PARTS",
    "LeRobotExport",
    "LeRobotInfo",
    "export_lerobot",
]
