"""hands-data: typed, fast data tooling for the 3HANDS handover dataset.

The public API is re-exported here; see ``__all__``.
"""

from hands_data.errors import *  # noqa: F403
from hands_data.errors import __all__ as _errors_all

__version__ = "0.1.0"

from hands_data.conversion import convert, merge  # noqa: E402
from hands_data.dataset import Dataset, open_dataset  # noqa: E402
from hands_data.discovery import discover  # noqa: E402
from hands_data.handovers import derive_handovers, transfer_region  # noqa: E402
from hands_data.io.annotations import read_annotations  # noqa: E402
from hands_data.io.audio import read_audio, read_audio_windows
from hands_data.io.bvh import read_bvh, write_bvh  # noqa: E402
from hands_data.io.fbx import fbx_takes, read_fbx, write_fbx  # noqa: E402
from hands_data.io.transcripts import read_transcript  # noqa: E402
from hands_data.motion import EndSite, Motion  # noqa: E402
from hands_data.records import (  # noqa: E402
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
from hands_data.skeleton_profile import CAPTURY69, match_profile  # noqa: E402
from hands_data.sync import (  # noqa: E402
    SENSITIVE_CLAP_PARAMS,
    ClapParams,
    SyncResult,
    clap_windows,
    detect_audio_claps,
    detect_motion_claps,
    find_claps,
    synchronize,
)

__all__ = [
    *_errors_all,
    "ACTIVITIES",
    "Activity",
    "Actor",
    "CAPTURY69",
    "ClapParams",
    "Dataset",
    "DatasetManifest",
    "EndSite",
    "Handover",
    "Motion",
    "SENSITIVE_CLAP_PARAMS",
    "Skeleton",
    "SyncInfo",
    "SyncResult",
    "Take",
    "Utterance",
    "__version__",
    "activity_by_id",
    "clap_windows",
    "convert",
    "derive_handovers",
    "detect_audio_claps",
    "detect_motion_claps",
    "discover",
    "fbx_takes",
    "find_claps",
    "match_profile",
    "merge",
    "open_dataset",
    "read_annotations",
    "read_audio",
    "read_audio_windows",
    "read_bvh",
    "read_fbx",
    "read_transcript",
    "synchronize",
    "transfer_region",
    "write_bvh",
    "write_fbx",
]
