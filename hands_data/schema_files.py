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
    Participant,
    Skeleton,
    SkeletonProfile,
    SyncInfo,
    Take,
    Utterance,
)
from hands_data.skeleton_profile import CAPTURY69

__all__ = ["json_schemas", "schema_files", "write_schemas"]

_MODELS: tuple[type[BaseModel], ...] = (
    SkeletonProfile, Skeleton, Activity, Participant, Actor, Handover, Utterance, SyncInfo,
    Take, DatasetManifest,
)


def _snake(name: str) -> str:
    return re.sub(r"(?<!^)(?=[A-Z])", "_", name).lower()


def json_schemas() -> dict[str, str]:
    """File name -> JSON text of every record's JSON Schema (deterministic)."""
    out = {}
    for model in _MODELS:
        schema = model.model_json_schema()
        schema["$id"] = f"https://hands-data.invalid/schemas/{_snake(model.__name__)}.schema.json"
        out[f"{_snake(model.__name__)}.schema.json"] = json.dumps(schema, indent=2, sort_keys=True) + "\n"
    return out


def schema_files() -> dict[str, str]:
    """Relative path -> text of every generated schema file."""
    from hands_data.export.mcap.schemas import own_schema_files
    from hands_data.split.manifest import json_schemas as split_json_schemas
    from hands_data.stats.record import json_schemas as stats_json_schemas

    files = dict(json_schemas())
    files["captury69.profile.json"] = CAPTURY69.model_dump_json(indent=2) + "\n"
    files.update(table_layouts())
    files.update({f"mcap/{name}": text for name, text in own_schema_files().items()})
    files.update(split_json_schemas())
    files.update(stats_json_schemas())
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
