"""A short pandas analysis of a converted dataset.

    hands-data convert examples/session --out out/example
    python examples/pandas_analysis.py out/example

Prints per-take duration, the robot participant's right-hand travel, and the closest
approach of the two right hands in each take.
"""

from __future__ import annotations

import sys

import numpy as np
import pandas as pd

import hands_data as hd


def main(path: str) -> None:
    ds = hd.open_dataset(path)
    takes = ds.takes()[["take_id", "pair", "activity", "duration_s", "n_handovers", "frame_period_ns"]]
    rows = []
    for take_id, period_ns in zip(takes.take_id, takes.frame_period_ns, strict=True):
        robot = ds.positions(take_id, "robot")
        primary = ds.positions(take_id, "primary")
        j_robot = ds.joint_names(take_id, "robot").index("RightHand")
        j_prim = ds.joint_names(take_id, "primary").index("RightHand")
        hand = robot[:, j_robot].astype(np.float64)
        travel = float(np.linalg.norm(np.diff(hand, axis=0), axis=1).sum())
        gap = np.linalg.norm(hand - primary[:, j_prim], axis=1)
        rows.append({"take_id": take_id, "robot_hand_travel_m": travel,
                     "closest_hands_m": float(gap.min()),
                     "closest_at_s": float(np.argmin(gap) * period_ns / 1e9)})
    table = takes.drop(columns="frame_period_ns").merge(pd.DataFrame(rows), on="take_id")
    with pd.option_context("display.width", 120, "display.max_columns", 20):
        print(table.round(3).to_string(index=False))


if __name__ == "__main__":
    main(sys.argv[1] if len(sys.argv) > 1 else "out/example")
