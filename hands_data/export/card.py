"""The dataset card: ``README.md`` with the YAML header Hugging Face ``datasets`` reads.

Without a card ``datasets`` guesses splits from file names and can silently drop rows, so
one is written with every dataset; each table gets a config with one split, ``full``, and
``frames`` is the default (``load_dataset(OUT)`` without a config name).
"""

from __future__ import annotations

from collections.abc import Sequence

from hands_data._version import __version__
from hands_data.domain.conventions import SCHEMA_VERSION
from hands_data.domain.records import Take
from hands_data.store.layout import (
    FRAMES_GLOB,
    FRAMES_PATH,
    HANDOVERS_TABLE,
    TAKES_TABLE,
    UTTERANCES_TABLE,
)

__all__ = ["CARD_COMMANDS", "dataset_card"]

#: The ``hands-data`` commands the card names, with what each gives from a converted dataset:
#: only commands that exist (``tests/test_cli_messages.py`` checks each against the CLI). A
#: command that reads a converted dataset adds its line here.
CARD_COMMANDS: tuple[tuple[str, str], ...] = (
    ("hands-data sync-report OUT", "every take's audio-motion sync, worst first"),
    ("hands-data stats OUT --report report/", "the paper's analyses and a mocap quality check"),
    ("hands-data split OUT --name NAME", "leak-free training windows, split by participant"),
    ("hands-data export-lerobot OUT --out lr/ --split NAME", "a LeRobot v3.0 dataset, statistics "
     "from the split's training episodes only"),
    ("hands-data export-mcap OUT", "MCAP logs for Foxglove"),
    ("hands-data snapshot OUT TAKE -o x.glb", "both skeletons of a frame as glTF"),
)


def dataset_card(takes: Sequence[Take], n_handovers: int, n_utterances: int) -> str:
    """A Hugging Face dataset card: YAML configs for each table so no split is guessed.

    Tables without rows get no config: `datasets` cannot load an empty Parquet file.
    """
    frames = sum(t.n_frames * len(t.actors) for t in takes)
    pairs = sorted({t.pair for t in takes})
    tables = [("frames", f'"{FRAMES_GLOB}"', frames), ("takes", TAKES_TABLE, len(takes)),
              ("handovers", HANDOVERS_TABLE, n_handovers),
              ("utterances", UTTERANCES_TABLE, n_utterances)]
    present = [(name, path) for name, path, rows in tables if rows > 0]
    lines = [  # the first table with rows (frames, unless there are none) is the default
        f"- config_name: {name}\n" + ("  default: true\n" if i == 0 else "")
        + f"  data_files:\n  - split: full\n    path: {path}"
        for i, (name, path) in enumerate(present)
    ]
    configs = ("\n" + "\n".join(lines)) if lines else " []"
    empty = [name for name, _, rows in tables if rows == 0]
    note = (f"\nTables without rows, and so without a config: {', '.join(empty)}.\n" if empty else "")
    commands = "\n".join(f"* `{cmd}`: {what}." for cmd, what in CARD_COMMANDS)
    default = f"; `{present[0][0]}` is the default config" if present else ""
    return f"""---
license: other
pretty_name: 3HANDS (converted by hands-data {__version__})
configs:{configs}
---

# 3HANDS, converted

Converted by hands-data {__version__} (schema {SCHEMA_VERSION}): {len(takes)} takes,
{frames} actor-frames, {n_handovers} handovers, {n_utterances} utterances,
pairings: {", ".join(pairs) or "none"}.

* `{FRAMES_PATH.format(take_id="<take>", actor="<actor>")}`: one row per frame, with `pair`,
  `take_id` and `actor` as columns; `positions` are J*3 float32 world positions in metres
  (Y up), `rotations` J*4 float32 local unit quaternions (x, y, z, w); joint names in the
  file's schema metadata (`hands_data.joint_names`).
* `takes.parquet`, `handovers.parquet`, `utterances.parquet`: one row per take / handover /
  utterance.
* `dataset.json`: the manifest with the sha256 of every source and output.

Every config has one split named `full`{default}: split by participant with
`hands-data split`, never by row.
{note}
Commands of hands-data that read this folder:

{commands}
"""
