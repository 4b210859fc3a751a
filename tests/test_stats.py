"""hands_data.stats analyses against the synthetic generator's truth (truth.json) and its
documented parameters (docs/synth.md), never against the code's own output."""

from __future__ import annotations

import json
from collections import Counter

import numpy as np
import pyarrow.parquet as pq
import pytest
from scipy.spatial.transform import Rotation

from hands_data import stats
from hands_data.errors import DatasetError, NoHandoversError, SchemaVersionError
from hands_data.stats import analyse
from hands_data.store.dataset import open_dataset

from .stats_data import DAMAGED, sparse_dataset, stats_dataset

# docs/synth.md: "The meeting point is 12 cm to the right of the primary's right hip, 10 cm above
# it (18 cm for head-level activities) and 24 cm in front of it (28 cm for mid-air activities),
# with ±3 cm jitter"; the right hip joint is the profile's RightUpLeg offset (docs/skeleton.md:
# (-0.09, -0.065, 0) m at 1.75 m, x is the left); every offset scales with height / 1.75 m.
MEET_RIGHT, MEET_UP, MEET_UP_HEAD, MEET_FRONT, MEET_FRONT_MID_AIR = 0.12, 0.10, 0.18, 0.24, 0.28
HIP_RIGHT, HIP_UP = 0.09, -0.065
JITTER = 0.03
# the palms' slow +-4 mm wobble and the transfer frame's rounding inside the 0.3 s dwell
SLACK = 0.01
HEAD = {"sunscreen-face", "shampoo-hair", "blow-dry-hair", "picture-high", "clean-window", "paint-wall-high"}
MID_AIR = {"picture-low", "picture-high", "hammer-nail", "clean-window", "paint-wall-low", "paint-wall-high"}
# docs/synth.md: durations are drawn with mean 2.244 s, sd 0.854 s and never under 0.8 s
DUR_MEAN, DUR_SD, DUR_MIN = 2.244, 0.854, 0.8
FRAME_S = 0.04


@pytest.fixture(scope="module")
def data(synthetic, tmp_path_factory):
    return stats_dataset(synthetic, tmp_path_factory)


@pytest.fixture(scope="module")
def ds(data):
    return open_dataset(data.out)


@pytest.fixture(scope="module")
def result(ds):
    return analyse(ds)


def _row(df, level, key):
    r = df[(df["level"] == level) & (df["key"] == key)]
    assert len(r) == 1, (level, key)
    return r.iloc[0]


# --- counts -------------------------------------------------------------------------------------
def test_counts_match_truth(data, result):
    truths = data.truths()
    seg = [(t, s["kind"]) for t, tr in truths.items() for s in tr["segments"]]
    c = result.counts
    assert _row(c, "all", "all")[["takes", "handovers", "hand_over", "take_back"]].tolist() == [
        len(truths), len(seg), sum(k == "hand-over" for _, k in seg), sum(k == "take-back" for _, k in seg)]
    by_act = Counter(truths[t]["activity_id"] for t, _ in seg)
    for act, n in by_act.items():
        assert _row(c, "activity", act)["handovers"] == n
    takes_by_pair = Counter(tr["pair"] for tr in truths.values())
    for pair, n in takes_by_pair.items():
        r = _row(c, "pairing", pair)
        assert r["takes"] == n
        assert r["handovers"] == sum(len(tr["segments"]) for tr in truths.values() if tr["pair"] == pair)
    # couples: a pairing and its reverse (P01-P02, P02-P01) are one couple
    couples = Counter("+".join(sorted(tr["pair"].split("-"))) for tr in truths.values())
    assert sorted(c.loc[c["level"] == "couple", "key"]) == sorted(couples) == ["P01+P02", "P03+P04"]
    for k, n in couples.items():
        assert _row(c, "couple", k)["takes"] == n


def test_repetitions_match_truth(data, result):
    reps = result.repetitions.set_index("take_id")
    for t, tr in data.truths().items():
        assert reps.loc[t, "repetitions"] == len({s["repetition"] for s in tr["segments"]}) == 2
        assert reps.loc[t, "handovers"] == len(tr["segments"])


# --- durations ----------------------------------------------------------------------------------
def test_durations_match_truth(data, result):
    """Annotated frames are the exact times rounded to the nearest 40 ms frame, so every
    duration is within one frame of truth.json's and the mean and sd within a frame too."""
    truths = data.truths()
    exact = {t: [s["end_s"] - s["start_s"] for s in tr["segments"]] for t, tr in truths.items()}
    every = np.concatenate([np.array(v) for v in exact.values()])
    d = result.durations
    r = _row(d, "all", "all")
    assert r["n"] == every.size
    assert abs(r["mean_s"] - every.mean()) <= FRAME_S
    assert abs(r["sd_s"] - every.std(ddof=1)) <= FRAME_S
    for act in {tr["activity_id"] for tr in truths.values()}:
        v = np.concatenate([np.array(exact[t]) for t, tr in truths.items() if tr["activity_id"] == act])
        ra = _row(d, "activity", act)
        assert ra["n"] == v.size and abs(ra["mean_s"] - v.mean()) <= FRAME_S
        assert abs(ra["max_s"] - v.max()) <= FRAME_S and abs(ra["min_s"] - v.min()) <= FRAME_S
    # the torso / head groups hold exactly the handovers of their activities
    head = np.concatenate([np.array(exact[t]) for t, tr in truths.items() if tr["activity_id"] in HEAD])
    assert _row(d, "height", "head")["n"] == head.size
    assert abs(_row(d, "height", "head")["mean_s"] - head.mean()) <= FRAME_S


def test_durations_follow_the_generator_parameters(result):
    """The generator's documented distribution: the sample mean lies within 4 standard errors
    (plus a frame of rounding) of 2.244 s, the sd within 35 % of 0.854 s (n = 60: the sd of a
    skewed sample varies more), and nothing is shorter than 0.8 s less a frame."""
    r = _row(result.durations, "all", "all")
    n = r["n"]
    assert abs(r["mean_s"] - DUR_MEAN) <= 4 * DUR_SD / np.sqrt(n) + FRAME_S
    assert abs(r["sd_s"] - DUR_SD) <= 0.35 * DUR_SD
    assert r["min_s"] >= DUR_MIN - FRAME_S


# --- regions of transfer ------------------------------------------------------------------------
def _nominal(data, take: str) -> np.ndarray:
    tr = data.truth(take)
    sc = data.participants[tr["primary_participant"]]
    act = tr["activity_id"]
    return sc * np.array([
        MEET_FRONT_MID_AIR if act in MID_AIR else MEET_FRONT,
        HIP_RIGHT + MEET_RIGHT,
        HIP_UP + (MEET_UP_HEAD if act in HEAD else MEET_UP),
    ])


def _naive_hip(data, take: str, frames: np.ndarray):
    """``(origin (N, 3), heading Rotation)`` of the primary's Hips at ``frames``, read here
    from the Parquet file with pyarrow and scipy (heading: the Hips' +Z on the floor)."""
    path = next((data.out / "frames").glob(f"**/part-{take}.primary.parquet"))
    t = pq.read_table(path)
    names = json.loads(t.schema.metadata[b"hands_data.joint_names"])
    j = names.index("Hips")
    pos = np.array(t.column("positions").to_pylist(), dtype=np.float64).reshape(t.num_rows, -1, 3)
    quat = np.array(t.column("rotations").to_pylist(), dtype=np.float64).reshape(t.num_rows, -1, 4)
    fwd = Rotation.from_quat(quat[frames, j]).apply([0.0, 0.0, 1.0])
    return pos[frames, j], Rotation.from_euler("y", np.arctan2(fwd[:, 0], fwd[:, 2])[:, None])


def test_transfer_points_match_truth(data, result):
    """Each handover's hip-frame point is truth.json's transfer point (the exact palm midpoint)
    in a hip frame computed here; 1 cm for the palm wobble and the rounded transfer frame."""
    pts = result.transfer_points
    assert len(pts) == sum(len(tr["segments"]) for tr in data.truths().values())
    for take, g in pts.groupby("take_id"):
        segs = data.truth(take)["segments"]
        k = np.array([int(h.rsplit("-h", 1)[1]) - 1 for h in g["handover_id"]])
        assert g["transfer_frame"].tolist() == [segs[i]["transfer_frame"] for i in k]
        truth_pt = np.array([segs[i]["transfer_point_m"] for i in k])
        origin, heading = _naive_hip(data, take, g["transfer_frame"].to_numpy())
        local = heading.inv().apply(truth_pt - origin)
        want = np.c_[local[:, 2], -local[:, 0], local[:, 1]]
        if take in DAMAGED:  # the planted damage moves palms in some takes; not the timing
            continue
        np.testing.assert_allclose(g[["front", "right", "up"]].to_numpy(), want, atol=SLACK)


def test_transfer_points_follow_the_generator_parameters(data, result):
    """The documented meeting point +- jitter: right and up always; front too, except where
    the generator pulls the point in because an arm cannot reach it (docs/synth.md): that
    only ever brings it back towards the shoulders (less front), here by under 6 cm."""
    pts = result.transfer_points
    clean = pts[~pts["take_id"].isin(list(DAMAGED))]
    pulled = 0
    for r in clean.itertuples():
        got = np.array([r.front, r.right, r.up])
        diff = got - _nominal(data, r.take_id)
        assert np.all(np.abs(diff[1:]) <= JITTER + SLACK), (r.handover_id, got)
        assert -JITTER - SLACK - 0.06 <= diff[0] <= JITTER + SLACK, (r.handover_id, got)
        pulled += diff[0] < -JITTER - SLACK
    assert pulled <= len(clean) // 4


def test_transfer_points_agree_with_the_stored_hip_frame(data, result):
    """The synthetic pelvis only turns about Y, so the heading frame equals the full pelvis
    frame that convert stores as rot_hip (x left, y up, z front)."""
    ho = pq.read_table(data.out / "handovers.parquet").to_pandas().set_index("handover_id")
    pts = result.transfer_points.set_index("handover_id")
    rot_hip = np.stack(ho.loc[pts.index, "rot_hip"].to_numpy())
    np.testing.assert_allclose(pts[["front", "right", "up"]].to_numpy(),
                               np.c_[rot_hip[:, 2], -rot_hip[:, 0], rot_hip[:, 1]], atol=1e-6)


def test_region_extents_match_the_generator(data, result):
    """Per activity (clean takes only): the extents lie inside the documented meeting point
    +- jitter of that activity's primaries (front: less the reach pull-in, as above); every
    transfer is on the right, the robot participant's side (the skew)."""
    pts = result.transfer_points
    regions = stats.transfer_regions(open_dataset(data.out), pts[~pts["take_id"].isin(list(DAMAGED))])
    truths = data.truths()
    for act in {tr["activity_id"] for t, tr in truths.items() if t not in DAMAGED}:
        takes = [t for t, tr in truths.items() if tr["activity_id"] == act and t not in DAMAGED]
        nom = np.array([_nominal(data, t) for t in takes])
        lo, hi = nom.min(0) - JITTER - SLACK, nom.max(0) + JITTER + SLACK
        lo[0] -= 0.06
        r = _row(regions, "activity", act)
        for k, ax in enumerate(("front", "right", "up")):
            assert lo[k] <= r[f"{ax}_min"] <= r[f"{ax}_mean"] <= r[f"{ax}_max"] <= hi[k], (act, ax)
        assert r["right_share"] == 1.0
    # head-level meeting points are 8 cm (x height / 1.75 m) higher than torso-level ones
    up = {h: _row(regions, "height", h)["up_mean"] for h in ("torso", "head")}
    assert 0.08 * 0.9 - 2 * JITTER <= up["head"] - up["torso"] <= 0.08 * 1.1 + 2 * JITTER


def test_palm_coverage_matches_a_naive_computation(data, result):
    """The primary's palms, recomputed here from the Parquet file with scipy: palm = mean of
    Hand, Index1 and Pinky1 (docs/skeleton.md), hip frame = Hips position and heading."""
    take = "P02-P01_paint-wall-high"
    path = next((data.out / "frames").glob(f"**/part-{take}.primary.parquet"))
    t = pq.read_table(path)
    names = json.loads(t.schema.metadata[b"hands_data.joint_names"])
    pos = np.array(t.column("positions").to_pylist(), dtype=np.float64).reshape(t.num_rows, -1, 3)
    quat = np.array(t.column("rotations").to_pylist(), dtype=np.float64).reshape(t.num_rows, -1, 4)
    hips = names.index("Hips")
    fwd = Rotation.from_quat(quat[:, hips]).apply([0.0, 0.0, 1.0])
    yaw = np.arctan2(fwd[:, 0], fwd[:, 2])
    heading = Rotation.from_euler("y", yaw[:, None])
    got = result.palm_points[result.palm_points["take_id"] == take]
    want = {}
    for hand, side in (("right", "Right"), ("left", "Left")):
        palm = pos[:, [names.index(f"{side}Hand"), names.index(f"{side}HandIndex1"),
                       names.index(f"{side}HandPinky1")]].mean(axis=1)
        local = heading.inv().apply(palm - pos[:, hips])
        want[hand] = np.c_[local[:, 2], -local[:, 0], local[:, 1]]
        g = got[got["hand"] == hand].sort_values("frame")
        np.testing.assert_allclose(g[["front", "right", "up"]].to_numpy(), want[hand], atol=1e-5)
    cov = stats.palm_coverage(open_dataset(data.out), got)
    r = cov[(cov["level"] == "all") & (cov["hand"] == "right")].iloc[0]
    assert r["frames"] == t.num_rows
    assert r["up_q99"] == pytest.approx(np.quantile(want["right"][:, 2], 0.99), abs=1e-6)
    assert r["right_share"] == pytest.approx((want["right"][:, 1] > 0).mean())


# --- sync ---------------------------------------------------------------------------------------
def test_sync_quality_matches_truth(data, result):
    s = result.sync.set_index("take_id")
    for t, tr in data.truths().items():
        r = s.loc[t]
        assert r["status"] == "synced" and r["n_claps"] == 6 and len(r["residuals_ms"]) == 6
        assert abs(r["offset_s"] - tr["offset_s"]) <= 0.002
        span = tr["claps_motion_s"][3] - tr["claps_motion_s"][0]
        if t not in DAMAGED:
            assert abs(r["drift_ppm"] - tr["drift_ppm"]) <= 2e-3 / span * 1e6
    worst = result.sync["max_residual_ms"].to_numpy()
    assert np.all(np.diff(worst) <= 0)  # all good: worst first is the largest residual first


# --- empty groups and bad input -----------------------------------------------------------------
def test_an_activity_without_handovers_is_empty_not_nan(tmp_path_factory):
    ds = open_dataset(sparse_dataset(tmp_path_factory))
    c = stats.counts(ds)
    assert _row(c, "activity", "neutral")[["takes", "handovers", "hand_over", "take_back"]].tolist() == [1, 0, 0, 0]
    d = stats.durations(ds)
    r = _row(d, "activity", "neutral")
    assert r["n"] == 0 and r[["mean_s", "sd_s", "min_s", "median_s", "max_s"]].isna().all()
    assert _row(d, "activity", "mount-mic")["n"] == 2
    g = stats.transfer_regions(ds)
    assert _row(g, "activity", "neutral")["n"] == 0
    reps = stats.repetitions(ds).set_index("take_id")
    assert reps.loc["P01-P02_neutral", ["handovers", "repetitions"]].tolist() == [0, 0]


def test_bad_input_is_a_clear_error(tmp_path, tmp_path_factory):
    (tmp_path / "empty").mkdir()
    with pytest.raises(DatasetError, match="not a converted dataset"):
        analyse(open_dataset(tmp_path / "empty"))
    no_ho = open_dataset(sparse_dataset(tmp_path_factory, with_handovers=False))
    for fn in (stats.counts, stats.durations, stats.transfer_points):  # analyse runs without them
        with pytest.raises(NoHandoversError, match=r"handovers\.parquet.*no handovers in 1 take"):
            fn(no_ho)
    newer = tmp_path / "newer"
    newer.mkdir()
    manifest = json.loads((no_ho.root / "dataset.json").read_text())
    manifest["schema_version"] = "2.0"
    (newer / "dataset.json").write_text(json.dumps(manifest))
    with pytest.raises(SchemaVersionError, match="schema version 2.0"):
        analyse(open_dataset(newer))


def test_no_handovers_error_pickles(tmp_path):
    import pickle

    e = pickle.loads(pickle.dumps(NoHandoversError(tmp_path / "handovers.parquet", 3)))
    assert isinstance(e, NoHandoversError) and e.n_takes == 3 and e.path == tmp_path / "handovers.parquet"


def test_import_is_lazy():
    import subprocess
    import sys

    code = ("import sys, hands_data.stats as s; assert 'hands_data.stats.quality' not in sys.modules; "
            "s.QualityThresholds; assert 'hands_data.stats.quality' in sys.modules; "
            "assert 'matplotlib' not in sys.modules")
    subprocess.run([sys.executable, "-c", code], check=True)
