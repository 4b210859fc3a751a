"""LeRobot's dataset format, version 3.0: the paths, sizes and default features it expects.

Written from LeRobot's documented layout (``lerobot.datasets``, ``CODEBASE_VERSION = "v3.0"``)::

    meta/info.json                               codebase version, fps, features, totals, paths
    meta/stats.json                              per-feature min, max, mean, std, count, quantiles
    meta/tasks.parquet                           one row per task: index = the task's text, task_index
    meta/episodes/chunk-000/file-000.parquet     one row per episode: length, tasks, where its rows are
    data/chunk-XXX/file-YYY.parquet              the frames, episode after episode, global ``index``
    README.md                                    dataset card (Hugging Face YAML header)

A data file holds whole episodes; a new file starts when the open one's size on disk plus the
next episode's estimate (the file's bytes per frame so far times the episode's frames) would
reach ``data_files_size_in_mb`` MiB; after ``chunks_size`` files the chunk index moves on.
"""

from __future__ import annotations

from typing import Final

__all__ = [
    "CODEBASE_VERSION", "CHUNKS_SIZE", "DATA_FILES_SIZE_IN_MB", "VIDEO_FILES_SIZE_IN_MB",
    "INFO_PATH", "STATS_PATH", "TASKS_PATH", "EPISODES_PATH", "DATA_PATH", "CARD_PATH",
    "DEFAULT_FEATURES", "QUANTILES", "QUANTILE_KEYS", "MIB", "data_path", "episodes_path",
    "next_file",
]

CODEBASE_VERSION: Final = "v3.0"
#: Files per chunk folder (LeRobot's ``DEFAULT_CHUNK_SIZE``).
CHUNKS_SIZE: Final = 1000
#: A data file is closed before it would reach this size, in MiB (``DEFAULT_DATA_FILE_SIZE_IN_MB``).
DATA_FILES_SIZE_IN_MB: Final = 100
#: Recorded in ``info.json`` as LeRobot does; this export has no videos.
VIDEO_FILES_SIZE_IN_MB: Final = 200
#: LeRobot's "MB" is 1024**2 bytes.
MIB: Final = 1024 * 1024

INFO_PATH: Final = "meta/info.json"
STATS_PATH: Final = "meta/stats.json"
TASKS_PATH: Final = "meta/tasks.parquet"
_CHUNK_FILE = "chunk-{chunk_index:03d}/file-{file_index:03d}"
EPISODES_PATH: Final = "meta/episodes/" + _CHUNK_FILE + ".parquet"
DATA_PATH: Final = "data/" + _CHUNK_FILE + ".parquet"
CARD_PATH: Final = "README.md"

#: The bookkeeping columns every LeRobot dataset has, after its own features, in this order.
#: LeRobot declares them with ``names: null``.
DEFAULT_FEATURES: Final[dict[str, str]] = {
    "timestamp": "float32",
    "frame_index": "int64",
    "episode_index": "int64",
    "index": "int64",
    "task_index": "int64",
}

#: The quantiles of ``stats.json`` (``q01`` … ``q99``).
QUANTILES: Final = (0.01, 0.10, 0.50, 0.90, 0.99)
QUANTILE_KEYS: Final = tuple(f"q{round(q * 100):02d}" for q in QUANTILES)


def data_path(chunk_index: int, file_index: int) -> str:
    """A data file, relative to the dataset root."""
    return DATA_PATH.format(chunk_index=chunk_index, file_index=file_index)


def episodes_path(chunk_index: int, file_index: int) -> str:
    """An episodes metadata file, relative to the dataset root."""
    return EPISODES_PATH.format(chunk_index=chunk_index, file_index=file_index)


def next_file(chunk_index: int, file_index: int, chunks_size: int = CHUNKS_SIZE) -> tuple[int, int]:
    """The (chunk, file) after ``(chunk_index, file_index)``: the next file, or file 0 of the
    next chunk after ``chunks_size`` files."""
    if file_index == chunks_size - 1:
        return chunk_index + 1, 0
    return chunk_index, file_index + 1
