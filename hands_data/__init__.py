"""hands-data: typed, fast data tooling for the 3HANDS handover dataset.

The public API is ``__all__``. Importing the package is cheap: the errors and the version
are loaded at once, every other name when it is first used (PEP 562), so ``import
hands_data`` loads no pandas, pyarrow or scipy until a function that needs them is called.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from importlib.machinery import ModuleSpec  # loaded with the interpreter (importlib.abc is not)
from types import ModuleType
from typing import TYPE_CHECKING, Any, cast

from hands_data._version import __version__
from hands_data.errors import *  # noqa: F403
from hands_data.errors import __all__ as _errors_all

#: public name -> the module that defines it (loaded on first use)
_LAZY: dict[str, str] = {
    "convert": "hands_data.pipeline.conversion",
    "merge": "hands_data.pipeline.conversion",
    "Dataset": "hands_data.store.dataset",
    "open_dataset": "hands_data.store.dataset",
    "discover": "hands_data.pipeline.discovery",
    "derive_handovers": "hands_data.pipeline.handovers",
    "transfer_region": "hands_data.pipeline.handovers",
    "read_annotations": "hands_data.io.annotations",
    "read_audio": "hands_data.io.audio",
    "read_audio_windows": "hands_data.io.audio",
    "read_bvh": "hands_data.io.bvh",
    "write_bvh": "hands_data.io.bvh",
    "fbx_stacks": "hands_data.io.fbx",
    "read_fbx": "hands_data.io.fbx",
    "write_fbx": "hands_data.io.fbx",
    "read_transcript": "hands_data.io.transcripts",
    "EndSite": "hands_data.domain.motion",
    "Motion": "hands_data.domain.motion",
    "ACTIVITIES": "hands_data.domain.records",
    "Activity": "hands_data.domain.records",
    "Actor": "hands_data.domain.records",
    "DatasetManifest": "hands_data.domain.records",
    "Handover": "hands_data.domain.records",
    "HandoverKind": "hands_data.domain.records",
    "Skeleton": "hands_data.domain.records",
    "SyncInfo": "hands_data.domain.records",
    "Take": "hands_data.domain.records",
    "Utterance": "hands_data.domain.records",
    "activity_by_id": "hands_data.domain.records",
    "CAPTURY69": "hands_data.domain.skeleton_profile",
    "match_profile": "hands_data.domain.skeleton_profile",
    "SENSITIVE_CLAP_PARAMS": "hands_data.sync",
    "ClapParams": "hands_data.sync",
    "SyncResult": "hands_data.sync",
    "clap_windows": "hands_data.sync",
    "detect_audio_claps": "hands_data.sync",
    "detect_motion_claps": "hands_data.sync",
    "find_claps": "hands_data.sync",
    "synchronize": "hands_data.sync",
    "ClockMap": "hands_data.domain.clock",
    # the analysis half: splits, the paper's analyses, the LeRobot export
    "Split": "hands_data.split.reader",
    "open_split": "hands_data.split.reader",
    "open_folds": "hands_data.split.reader",
    "make_split": "hands_data.split.make",
    "check_split": "hands_data.split.check",
    "analyse": "hands_data.stats.analysis",
    "write_report": "hands_data.stats.report",
    "export_lerobot": "hands_data.lerobot.export",
}
#: deprecated name -> (module, current name); kept for one release
_DEPRECATED: dict[str, tuple[str, str]] = {
    "fbx_takes": ("hands_data.io.fbx", "fbx_stacks"),
}

__all__ = [*_errors_all, "__version__", *sorted(_LAZY), *sorted(_DEPRECATED)]


def __getattr__(name: str) -> Any:
    if name in _LAZY:
        value = getattr(importlib.import_module(_LAZY[name]), name)
    elif name in _DEPRECATED:
        module, new = _DEPRECATED[name]
        warnings.warn(f"hands_data.{name} is deprecated; use hands_data.{new}",
                      DeprecationWarning, stacklevel=2)
        return getattr(importlib.import_module(module), new)
    else:
        raise AttributeError(f"module 'hands_data' has no attribute {name!r}")
    globals()[name] = value  # later lookups skip __getattr__
    return value


def __dir__() -> list[str]:
    return sorted(set(globals()) | set(__all__))


if TYPE_CHECKING:  # for type checkers and IDEs: the same names, eagerly
    from importlib.abc import Loader

    from hands_data.domain.clock import ClockMap  # noqa: F401
    from hands_data.domain.motion import EndSite, Motion  # noqa: F401
    from hands_data.domain.records import (  # noqa: F401
        ACTIVITIES,
        Activity,
        Actor,
        DatasetManifest,
        Handover,
        HandoverKind,
        Skeleton,
        SyncInfo,
        Take,
        Utterance,
        activity_by_id,
    )
    from hands_data.domain.skeleton_profile import CAPTURY69, match_profile  # noqa: F401
    from hands_data.io.annotations import read_annotations  # noqa: F401
    from hands_data.io.audio import read_audio, read_audio_windows  # noqa: F401
    from hands_data.io.bvh import read_bvh, write_bvh  # noqa: F401
    from hands_data.io.fbx import fbx_stacks, read_fbx, write_fbx  # noqa: F401
    from hands_data.io.transcripts import read_transcript  # noqa: F401
    from hands_data.lerobot.export import export_lerobot  # noqa: F401
    from hands_data.pipeline.conversion import convert, merge  # noqa: F401
    from hands_data.pipeline.discovery import discover  # noqa: F401
    from hands_data.pipeline.handovers import derive_handovers, transfer_region  # noqa: F401
    from hands_data.split.check import check_split  # noqa: F401
    from hands_data.split.make import make_split  # noqa: F401
    from hands_data.split.reader import Split, open_folds, open_split  # noqa: F401
    from hands_data.stats.analysis import analyse  # noqa: F401
    from hands_data.stats.report import write_report  # noqa: F401
    from hands_data.store.dataset import Dataset, open_dataset  # noqa: F401
    from hands_data.sync import (  # noqa: F401
        SENSITIVE_CLAP_PARAMS,
        ClapParams,
        SyncResult,
        clap_windows,
        detect_audio_claps,
        detect_motion_claps,
        find_claps,
        synchronize,
    )


# --- the import paths of modules that moved into subpackages in 0.x (the second architecture
# pass), kept working for one release. ``import hands_data.records`` (and ``from
# hands_data.records import Take``) gives the module now at ``hands_data.domain.records`` (the
# same module object, not a copy), with a ``DeprecationWarning`` naming the new path. The finder
# sits at the end of ``sys.meta_path``: it is asked only for a name nothing else found. It lives
# here, not in a module of its own, so that ``import hands_data`` reads no extra file.

#: old module path -> new module path
_MOVED: dict[str, str] = {
    f"hands_data.{old}": f"hands_data.{new}" for old, new in {
        "conversion": "pipeline.conversion", "assembly": "pipeline.assembly",
        "discovery": "pipeline.discovery", "handovers": "pipeline.handovers",
        "journal": "pipeline.journal",
        "dataset": "store.dataset", "dataset_checks": "store.checks", "integrity": "store.integrity",
        "locking": "store.locking", "layout": "store.layout", "outputs": "store.outputs",
        "runs": "store.run_folder",
        "records": "domain.records", "motion": "domain.motion",
        "skeleton_profile": "domain.skeleton_profile", "takedata": "domain.takedata",
        "conventions": "domain.conventions", "clock": "domain.clock", "intervals": "domain.intervals",
        "dataset_exports": "export.from_dataset", "reports": "stats.sync_report",
    }.items()
}


class _MovedFinder:
    """A meta path finder and loader (the protocols of ``importlib.abc.MetaPathFinder`` and
    ``Loader``, without importing that module)."""

    def find_spec(self, fullname: str, path: object = None, target: object = None) -> ModuleSpec | None:
        if fullname not in _MOVED:
            return None
        return ModuleSpec(fullname, cast("Loader", self))  # a Loader by its methods

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return None  # a placeholder; exec_module puts the real module in its place

    def exec_module(self, module: ModuleType) -> None:
        new = _MOVED[module.__name__]
        warnings.warn(f"{module.__name__} has moved to {new}; the old path goes in the next release",
                      DeprecationWarning, stacklevel=2)
        # the import system returns what sys.modules holds under the old name after this call
        sys.modules[module.__name__] = importlib.import_module(new)


if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
    sys.meta_path.append(_MovedFinder())
