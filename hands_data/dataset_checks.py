"""Reading a dataset for an analysis: under a shared lock, from one version of it, checked.

Every command that reads a dataset to make something from it (``stats``, ``export-lerobot``,
``split``, ``evaluate``) opens it with :func:`reading_dataset`: a shared lock is held for the
whole read (:func:`hands_data.locking.reader_lock`: no writer can rewrite the dataset under the
reader, and a writer already at work is named), the sha256 of the ``dataset.json`` read is
recorded (products carry it, so a changed dataset shows them stale), and :func:`check_dataset`
makes the one validation every reader shares.
"""

from __future__ import annotations

from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

from hands_data.dataset import Dataset, open_dataset
from hands_data.locking import reader_lock

__all__ = ["check_dataset", "reading_dataset"]


def check_dataset(ds: Dataset) -> None:
    """The checks every reader of a dataset makes before it uses it; raises ``DatasetError``
    naming the file and the take (see the module's docstring)."""
    ds.takes()  # the tables' columns (Dataset._table checks them against the layout)


@contextmanager
def reading_dataset(path: str | Path | Dataset, operation: str, *, verify: bool = False,
                    check: bool = True) -> Iterator[Dataset]:
    """The dataset at ``path`` (a folder, or an opened :class:`Dataset`, opened again under the
    lock), held under a shared lock for the block, checked (:func:`check_dataset`) unless
    ``check`` is false. ``verify``: hash every file first (``open_dataset(verify=True)``).
    Raises ``DatasetLockedError`` while a writer holds the dataset."""
    root = path.root if isinstance(path, Dataset) else Path(path)
    with reader_lock(root, operation):
        ds = open_dataset(root, verify=verify)
        if check:
            check_dataset(ds)
        yield ds
