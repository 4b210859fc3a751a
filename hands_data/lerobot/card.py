"""The dataset card of a LeRobot export: ``README.md`` with the YAML header Hugging Face reads.

As LeRobot's own cards: ``task_categories: [robotics]``, the ``LeRobot`` tag and one
``default`` config over ``data/*/*.parquet``, so the Hub's viewer and ``datasets`` read the
frames; the body says what every feature holds and which episodes are train and test.
"""

from __future__ import annotations

import json

from hands_data.lerobot.manifest import LeRobotInfo

__all__ = ["dataset_card"]


def dataset_card(info: LeRobotInfo) -> str:
    """The card's text for an export described by ``info``."""
    hd = info.hands_data
    splits = ", ".join(f"`{k}` episodes {v}" for k, v in info.splits.items())
    if hd.split is not None:
        s = hd.split
        fold = f", fold {s.fold}" if s.fold is not None else ""
        split_text = (f"Split `{s.name}` ({s.scheme} scheme, seed {s.seed}{fold}; split.json sha256 "
                      f"`{s.manifest_sha256[:12]}…`): test participants {', '.join(s.test_participants)}.")
    else:
        split_text = "No split was given: every episode is in `train`."
    info_json = json.dumps(info.model_dump(mode="json"), indent=4)
    return f"""---
license: other
task_categories:
- robotics
tags:
- LeRobot
- 3HANDS
- handover
configs:
- config_name: default
  data_files: data/*/*.parquet
---

# 3HANDS handovers, as a LeRobot dataset

Exported by hands-data {hd.tool_version} from a converted 3HANDS dataset whose dataset.json
has the sha256 `{hd.dataset.manifest_sha256}` (read under the dataset's lock: every episode
comes from that version): {info.total_episodes} episodes (one per take),
{info.total_frames} frames at {info.fps} fps, {info.total_tasks} tasks. LeRobot format
{info.codebase_version}; load it with `LeRobotDataset(repo_id, root=<this folder>)`.

* `observation.state` ({info.features["observation.state"].shape[0]} floats): {hd.state.layout}.
  Parts: {", ".join(hd.state.parts)}; {len(hd.state.joints)} primary joints ({hd.state.joint_set}).
* `observation.handover_state` (3 floats): {hd.handover_state}.
* `action` (3 floats): {hd.action.description}.
* `task`: {hd.task}.
* Episodes: {hd.episodes}. Coordinates: {hd.frame}. Timestamps: {hd.timestamp}.

Splits (`meta/info.json`): {splits}. {split_text}
The Hub's `default` config reads every data file as one split named `train` (LeRobot's
convention); use the episode ranges above (`episode_index`) to tell train from test.

**Statistics** (`meta/stats.json`): {hd.stats.note}.

[meta/info.json](meta/info.json):
```json
{info_json}
```
"""
