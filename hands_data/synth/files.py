"""A generated take's files, as ``docs/export-layout.md`` names them, each written atomically
by the io layer's writer for its format."""

from __future__ import annotations

import dataclasses
import importlib
import json
import os
from collections.abc import Callable, Mapping
from pathlib import Path

from hands_data.atomic import atomic_write_text
from hands_data.domain.motion import Motion
from hands_data.errors import ExportError
from hands_data.io.annotations import write_annotations_csv, write_holder_csv
from hands_data.io.audio import write_wav
from hands_data.io.bvh import write_bvh
from hands_data.io.transcripts import write_srt
from hands_data.synth.records import Format, GeneratedTake

__all__ = ["FORMATS", "ROLES", "check_format", "write_take"]

#: The values of ``format``.
FORMATS = ("bvh", "fbx", "both")
#: The actors of a take, in the order their files are written.
ROLES = ("primary", "robot")


def _fbx_writer() -> Callable[[Mapping[str, Motion], Path], object]:
    """``hands_data.io.fbx.write_fbx``, or an ``ExportError`` that says it is missing."""
    try:
        mod = importlib.import_module("hands_data.io.fbx")
        return mod.write_fbx
    except (ImportError, AttributeError) as exc:
        raise ExportError(
            f"format 'fbx'/'both' needs hands_data.io.fbx.write_fbx, which is not available "
            f"({type(exc).__name__}: {exc}); use format='bvh'"
        ) from exc


def check_format(fmt: str) -> None:
    """Raise ``ValueError`` for an unknown ``fmt``, ``ExportError`` when it needs the FBX writer
    and that is not available (so a session fails before it writes anything)."""
    if fmt not in FORMATS:
        raise ValueError(f"format must be one of {FORMATS}, got {fmt!r}")
    if fmt in ("fbx", "both"):
        _fbx_writer()


def write_take(result: GeneratedTake, folder: str | os.PathLike[str], *, format: Format = "bvh",
               bvh_precision: int = 6) -> list[Path]:
    """Write one take's files into ``folder`` (created) as ``docs/export-layout.md`` names them:
    ``primary.bvh``/``robot.bvh`` (millimetres, like Captury) and/or ``take.fbx`` (both actors,
    namespaces ``primary``/``robot``), ``audio.wav``, ``annotations.csv``, ``holder.csv``,
    ``transcript.srt``, ``truth.json``. Every file is written atomically (a failure leaves the
    files written so far, none half-written); existing files of those names are replaced.
    Returns the written paths."""
    check_format(format)
    d = Path(folder)
    d.mkdir(parents=True, exist_ok=True)
    written: list[Path] = []
    if format in ("bvh", "both"):
        for role in ROLES:
            p = d / f"{role}.bvh"
            write_bvh(dataclasses.replace(result.motions[role], actor=None), p, unit="mm",
                      precision=bvh_precision)
            written.append(p)
    if format in ("fbx", "both"):
        p = d / "take.fbx"
        _fbx_writer()({role: result.motions[role] for role in ROLES}, p)
        written.append(p)
    if result.audio is not None:
        p = d / "audio.wav"
        write_wav(p, result.audio, result.truth.audio_rate)
        written.append(p)
    p = d / "annotations.csv"
    write_annotations_csv(p, result.truth.segments)
    written.append(p)
    p = d / "holder.csv"
    write_holder_csv(p, result.holder)
    written.append(p)
    p = d / "transcript.srt"
    write_srt(p, result.truth.utterances)
    written.append(p)
    p = d / "truth.json"
    atomic_write_text(p, json.dumps(result.truth.to_dict(), indent=2) + "\n")
    written.append(p)
    return written
