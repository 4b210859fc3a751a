"""Run by ``tests/test_lerobot_oracle.py`` inside the oracle's own virtual environment (LeRobot's
dataset code, no hands-data): load an export with ``LeRobotDataset`` and print what it returns
as JSON on stdout.

argv: the export's folder, then a JSON request ``{"frames": [...], "chunk_frames": [...],
"horizon": H, "episodes": [...]}``.
"""

from __future__ import annotations

import json
import sys
from pathlib import Path


def _plain(v: object) -> object:
    if hasattr(v, "tolist"):
        return v.tolist()
    return v


def main() -> None:
    import torch
    from ledataset.datasets.lerobot_dataset import LeRobotDataset, LeRobotDatasetMetadata

    torch.set_num_threads(1)
    root = Path(sys.argv[1])
    req = json.loads(sys.argv[2])
    repo = "local/hands-data-export"
    meta = LeRobotDatasetMetadata(repo, root=root)
    ds = LeRobotDataset(repo, root=root)
    out: dict[str, object] = {
        "len": len(ds), "num_episodes": ds.num_episodes, "fps": ds.fps, "features": list(ds.features),
        "total_tasks": meta.total_tasks, "tasks": list(meta.tasks.index),
        "stats": {k: {s: _plain(v) for s, v in st.items()} for k, st in meta.stats.items()},
        "episode_lengths": [int(x) for x in meta.episodes["length"]],
    }
    out["frames"] = {str(i): {k: _plain(v) for k, v in ds[i].items()} for i in req["frames"]}
    h = req["horizon"]
    chunked = LeRobotDataset(repo, root=root, delta_timestamps={"action": [k / ds.fps for k in range(h)]})
    out["chunks"] = {}
    for i in req["chunk_frames"]:
        item = chunked[i]
        out["chunks"][str(i)] = {k: _plain(item[k]) for k in ("action", "action_is_pad", "index", "episode_index",
                                                              "frame_index")}
    batch = next(iter(torch.utils.data.DataLoader(chunked, batch_size=4, shuffle=False)))
    out["batch_shapes"] = {k: list(v.shape) for k, v in batch.items() if hasattr(v, "shape")}
    subset = LeRobotDataset(repo, root=root, episodes=req["episodes"])
    out["subset"] = {"len": len(subset), "first_index": int(subset[0]["index"]),
                     "episode_indices": sorted({int(e) for e in subset.hf_dataset["episode_index"]})}
    print(json.dumps(out))


if __name__ == "__main__":
    main()
