"""hands-data: typed, fast data tooling for the 3HANDS handover dataset.

The public API is re-exported here; see ``__all__``.
"""

from hands_data.errors import *  # noqa: F403
from hands_data.errors import __all__ as _errors_all

__version__ = "0.1.0"

from hands_data.conversion import convert, merge  # noqa: E402
from hands_data.dataset import Dataset, open_dataset  # noqa: E402
from hands_data.io.bvh import read_bvh, write_bvh  # noqa: E402
from hands_data.io.fbx import fbx_takes, read_fbx, write_fbx  # noqa: E402
from hands_data.motion import EndSite, Motion  # noqa: E402
from hands_data.profile import CAPTURY69, match_profile  # noqa: E402
from hands_data.schema import (  # noqa: E402
    ACTIVITIES,
    Activity,
    Actor,
    DatasetManifest,
    Handover,
    Skeleton,
    SyncInfo,
    Take,
    Utterance,
    activity_by_id,
)
from hands_data.take import discover  # noqa: E402

__all__ = [
    *_errors_all,
    "ACTIVITIES",
    "Activity",
    "Actor",
    "CAPTURY69",
    "Dataset",
    "DatasetManifest",
    "EndSite",
    "Handover",
    "Motion",
    "Skeleton",
    "SyncInfo",
    "Take",
    "Utterance",
    "__version__",
    "activity_by_id",
    "convert",
    "discover",
    "fbx_takes",
    "match_profile",
    "merge",
    "open_dataset",
    "read_bvh",
    "read_fbx",
    "write_bvh",
    "write_fbx",
]
