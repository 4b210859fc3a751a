"""Every generated schema file of ``schemas/``: the records' JSON Schemas, the Captury-69
profile, the Parquet layouts and the MCAP message schemas (``hands-data schemas`` writes them,
CI checks the committed copies)."""

from __future__ import annotations

import json
import re
from pathlib import Path

from pydantic import BaseModel

from hands_data.atomic import atomic_write_text
from hands_data.domain.records import (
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
from hands_data.domain.skeleton_profile import CAPTURY69
from hands_data.errors import OutputExistsError
from hands_data.store.layout import table_layouts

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
    from hands_data.split.manifest import SCHEMA_MODELS as SPLIT_MODELS
    from hands_data.stats.record import SCHEMA_MODELS as STATS_MODELS
    from hands_data.store.run_folder import SCHEMA_MODELS as RUN_MODELS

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


def write_schemas(outdir: str | Path, *, force: bool = False) -> list[Path]:
    """Write the generated schema files into ``outdir``; returns the paths written (those that
    were missing or differed). A file there that differs from what would be written (edited
    by hand, or from another version) is kept: ``OutputExistsError`` names them, unless
    ``force``. Each file is written atomically."""
    d = Path(outdir)
    if d.exists() and not d.is_dir():
        raise OutputExistsError(f"{d}: exists and is not a folder", path=d)
    files = schema_files()
    changed = {rel: text for rel, text in files.items() if _differs(d / rel, text)}
    kept = [rel for rel in changed if (d / rel).exists()]
    if kept and not force:
        shown = ", ".join(kept[:6]) + (f" and {len(kept) - 6} more" if len(kept) > 6 else "")
        raise OutputExistsError(f"{d}: {len(kept)} schema file(s) differ from what this version writes "
                                f"({shown}); they are kept", path=d, remedy="force")
    written = []
    for rel, text in changed.items():
        p = d / rel
        if p.is_dir():
            raise OutputExistsError(f"{p}: is a folder, not a schema file", path=p)
        atomic_write_text(p, text)
        written.append(p)
    return written


def _differs(path: Path, text: str) -> bool:
    try:
        return path.read_bytes() != text.encode("utf-8")
    except OSError:
        return True
