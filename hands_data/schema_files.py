"""Every generated schema file of ``schemas/``: the records' JSON Schemas, the Captury-69
profile, the Parquet layouts and the MCAP message schemas (``hands-data schemas`` writes them,
CI checks the committed copies)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from pydantic import BaseModel

from hands_data.errors import OutputExistsError
from hands_data.layout import table_layouts
from hands_data.records import (
    Activity,
    Actor,
    DatasetManifest,
    Handover,
    JournalHeader,
    JournalTake,
    Participant,
    Skeleton,
    SkeletonProfile,
    StatCache,
    SyncInfo,
    Take,
    Utterance,
    WriterHolder,
)
from hands_data.skeleton_profile import CAPTURY69

__all__ = ["json_schemas", "schema_files", "write_schemas"]

#: (file stem, record) of every record that has a JSON Schema in schemas/
_MODELS: tuple[tuple[str, type[BaseModel]], ...] = tuple(
    (re.sub(r"(?<!^)(?=[A-Z])", "_", m.__name__).lower(), m)
    for m in (SkeletonProfile, Skeleton, Activity, Participant, Actor, Handover, Utterance,
              SyncInfo, Take, DatasetManifest, WriterHolder, StatCache, JournalHeader,
              JournalTake)
)


def _schema_text(stem: str, model: type[BaseModel]) -> str:
    schema = model.model_json_schema()
    schema["$id"] = f"https://hands-data.invalid/schemas/{stem}.schema.json"
    return json.dumps(schema, indent=2, sort_keys=True) + "\n"


def json_schemas() -> dict[str, str]:
    """File name -> JSON text of every record's JSON Schema (deterministic): the dataset's
    records, the split's files (``split.json``, ``norm.json``, ``columns.json``) and
    ``stats.json``, a LeRobot export's ``meta/info.json`` and ``meta/stats.json``, and a
    reference-model run's ``run.json`` and ``metrics.json``."""
    from hands_data.lerobot.manifest import SCHEMA_MODELS as LEROBOT_MODELS
    from hands_data.runs import SCHEMA_MODELS as RUN_MODELS
    from hands_data.split.manifest import SCHEMA_MODELS as SPLIT_MODELS
    from hands_data.stats.record import SCHEMA_MODELS as STATS_MODELS

    return {f"{stem}.schema.json": _schema_text(stem, model)
            for stem, model in (*_MODELS, *SPLIT_MODELS, *STATS_MODELS, *LEROBOT_MODELS, *RUN_MODELS)}


def schema_files() -> dict[str, str]:
    """Relative path -> text of every generated schema file."""
    from hands_data.export.mcap.schemas import own_schema_files

    files = dict(json_schemas())
    files["captury69.profile.json"] = CAPTURY69.model_dump_json(indent=2) + "\n"
    files.update(table_layouts())
    files.update({f"mcap/{name}": text for name, text in own_schema_files().items()})
    return files


def write_schemas(outdir: str | Path) -> list[Path]:
    """Write every generated schema file into ``outdir``; returns the paths written."""
    d = Path(outdir)
    if d.exists() and not d.is_dir():
        raise OutputExistsError(f"{d}: exists and is not a folder", path=d)
    written = []
    for rel, text in schema_files().items():
        p = d / rel
        p.parent.mkdir(parents=True, exist_ok=True)
        p.write_text(text, encoding="utf-8")
        written.append(p)
    return written
