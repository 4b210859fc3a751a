"""Shared fixtures: the real-file corpus (read in place, never copied) and temp folders."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
_DEFAULT_CORPUS = REPO.parent / "shared" / "corpus"


def corpus_dir() -> Path | None:
    """The corpus folder: ``$HANDS_DATA_CORPUS`` or ``../shared/corpus`` beside the repo."""
    env = os.environ.get("HANDS_DATA_CORPUS")
    p = Path(env) if env else _DEFAULT_CORPUS
    return p if p.is_dir() else None


def corpus_files(kind: str, suffix: str) -> list[Path]:
    d = corpus_dir()
    if d is None or not (d / kind).is_dir():
        return []
    return sorted((d / kind).glob(f"*{suffix}"))


def require_corpus(kind: str) -> Path:
    """Skip the calling test with a clear reason when the corpus folder is absent."""
    d = corpus_dir()
    if d is None or not (d / kind).is_dir():
        pytest.skip(
            f"real-file corpus not found ({kind}/): set HANDS_DATA_CORPUS or place it at "
            f"{_DEFAULT_CORPUS}"
        )
    return d / kind
