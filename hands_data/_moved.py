"""The import paths of modules that moved into subpackages in 0.x (the second architecture
pass), kept working for one release.

``import hands_data.records`` (and ``from hands_data.records import Take``) gives the module
now at ``hands_data.domain.records`` (the same module object, not a copy), with a
``DeprecationWarning`` naming the new path. The finder sits at the end of ``sys.meta_path``:
it is asked only for a name nothing else found.
"""

from __future__ import annotations

import importlib
import sys
import warnings
from importlib.machinery import ModuleSpec  # loaded with the interpreter (importlib.abc is not: 10 ms)
from types import ModuleType
from typing import TYPE_CHECKING, cast

if TYPE_CHECKING:
    from importlib.abc import Loader

__all__ = ["MOVED", "install"]

#: old module path -> new module path
MOVED: dict[str, str] = {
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
        if fullname not in MOVED:
            return None
        return ModuleSpec(fullname, cast("Loader", self))  # a Loader by its methods

    def create_module(self, spec: ModuleSpec) -> ModuleType | None:
        return None  # a placeholder; exec_module puts the real module in its place

    def exec_module(self, module: ModuleType) -> None:
        new = MOVED[module.__name__]
        warnings.warn(f"{module.__name__} has moved to {new}; the old path goes in the next release",
                      DeprecationWarning, stacklevel=2)
        # the import system returns what sys.modules holds under the old name after this call
        sys.modules[module.__name__] = importlib.import_module(new)


def install() -> None:
    """Put the finder at the end of ``sys.meta_path`` (once)."""
    if not any(isinstance(f, _MovedFinder) for f in sys.meta_path):
        sys.meta_path.append(_MovedFinder())
