"""The dataset card: ``README.md`` with the YAML header Hugging Face ``datasets`` reads.

Without a card ``datasets`` guesses splits from file names and can silently drop rows, so
one is written with every dataset; each table gets a config with one split, ``full``.
"""

from __future__ import annotations

from collections.abc import Sequence

from hands_data._version import __version__
from hands_data.conventions import SCHEMA_VERSION
from hands_data.layout import FRAMES_DIR, HANDOVERS_TABLE, TAKES_TABLE, UTTERANCES_TABLE
from hands_data.records import Take

__all__ = ["dataset_card"]


def dataset_card(takes: Sequence[Take], n_handovers: int, n_utterances: int) -> str:
    """A Hugging Face dataset card: YAML configs for each table so no split is guessed.

    Tables without rows get no config: `datasets` cannot load an empty Parquet file.
    """
    frames = sum(t.n_frames * len(t.actors) for t in takes)
    pairs = sorted({t.pair for t in takes})
    tables = [("frames", f'"{FRAMES_DIR}/*/*.parquet"', frames), ("takes", TAKES_TABLE, len(takes)),
              ("handovers", HANDOVERS_TABLE, n_handovers),
              ("utterances", UTTERANCES_TABLE, n_utterances)]
    lines = [
        f"- config_name: {name}\n  data_files:\n  - split: full\n    path: {path}"
        for name, path, rows in tables if rows > 0
    ]
    configs = ("\n" + "\n".join(lines)) if lines else " []"
    empty = [name for name, _, rows in tables if rows == 0]
    note = (f"\nTables without rows, and so without a config: {', '.join(empty)}.\n" if empty else "")
    return f"""---
license: other
pretty_name: 3HANDS (converted by hands-data {__version__})
configs:{configs}
---

# 3HANDS, converted

Converted by hands-data {__version__} (schema {SCHEMA_VERSION}): {len(takes)} takes,
{frames} actor-frames, {n_handovers} handovers, {n_utterances} utterances,
pairings: {", ".join(pairs) or "none"}.

* `frames/pair=<pair>/part-<take>.<actor>.parquet`: one row per frame; `positions` are
  J*3 float32 world positions in metres (Y up), `rotations` J*4 float32 local unit quaternions
  (x, y, z, w); joint names in the file's schema metadata (`hands_data.joint_names`).
* `takes.parquet`, `handovers.parquet`, `utterances.parquet`: one row per take / handover /
  utterance.
* `dataset.json`: the manifest with the sha256 of every source and output.

Every config has one split named `full`: split by participant pair with `hands-data split`,
never by row.
{note}"""
