"""``hands-data evaluate``: a saved run on its split's test side, in the paper's layout.

Reads the run's checkpoints (no retraining), evaluates every task it has on the test side of
the split (the run's own, or another with the same ``split.json``), and writes
``metrics.json`` (``hands_data.store.run_folder.Metrics``) and ``report.md``:

- trajectory (spec §2.8): the frames ``[t_on, t_end)`` of every test event with ``T`` frames of
  history; non-AR (ground-truth robot history) and AR (one rollout per event from ``t_on``)
  with the latents of ``svae.eval.latent`` (default all three: ``lc_mean`` (deployable),
  ``posterior_mean`` and ``zero``), beside copy-last and constant velocity (non-AR), hold and
  the Kalman baseline triggered at the ground-truth onset (AR); Euclidean and per-axis MAE in
  cm, pooled per activity;
- ROT (§3.5): palm-midpoint MAE (cm), direction angle and MEAE (rad) on the test rot windows
  and at the onset only, beside the training mean;
- timing (§4.3): per-event accuracy with ``k/n`` and per-frame metrics over every frame of the
  test takes with a window, beside the majority class;
- joint importance (§6) of every model on up to ``IMPORTANCE_WINDOWS`` test windows.

One writer per run: ``evaluate`` holds the run folder's writer lock (``run.run_lock``), so it
is refused while ``train-reference`` writes the run, and the reverse. The dataset is read under
its shared reader lock (``reading_dataset``) for the whole evaluation, so a ``convert`` cannot
rewrite it meanwhile (and one at work refuses the evaluation). Refused before any evaluation:
a run whose dataset changed since it was trained (its marker's ``dataset.json`` sha256), a task
run.json lists without its checkpoint, a checkpoint with NaN or infinite tensors, a seed
outside ``0..MAX_SEED``, split rows outside the split's arrays.
"""

from __future__ import annotations

import os
from collections.abc import Callable
from contextlib import ExitStack
from pathlib import Path
from typing import Any, TypeVar

import numpy as np
import torch

from hands_data._version import __version__
from hands_data.atomic import atomic_write_text
from hands_data.errors import (
    RunError,
    SplitError,
    SplitMismatchError,
    StaleSplitError,
    validation_summary,
)
from hands_data.models import baseline as bl
from hands_data.models.checkpoint import check_checkpoint, read_checkpoint
from hands_data.models.config import ModelsConfig, saved_config
from hands_data.models.data import (
    SplitEventSource,
    SplitTrajectorySource,
    SplitWindowSource,
    check_split_for,
    split_hash,
    split_layout,
)
from hands_data.models.importance import joint_importance, rot_output, svae_output, timing_output
from hands_data.models.inference import predict_events, predict_rot, predict_trajectory
from hands_data.models.metrics import (
    Event,
    TimingTrace,
    rot_metrics,
    timing_metrics,
    trajectory_metrics,
)
from hands_data.models.paper import PAPER, paper_column, versus_paper
from hands_data.models.rot import RotCVAE
from hands_data.models.run import check_device, check_seed, run_lock, task_epochs
from hands_data.models.svae import SVAE, LatentController
from hands_data.models.timing import TimingClassifier
from hands_data.models.training import (
    apply_threads,
    build_rot,
    build_timing,
    build_trajectory,
    check_model_size,
    training_state,
)
from hands_data.split import Split, open_split
from hands_data.split.features import PALM_JOINTS, to_canonical_points, to_world_points
from hands_data.store.checks import reading_dataset
from hands_data.store.dataset import Dataset
from hands_data.store.layout import SPLIT_JSON, events_file
from hands_data.store.outputs import output_status
from hands_data.store.run_folder import (
    CHECKPOINTS,
    FOLDS_JSON,
    METRICS_JSON,
    REPORT_MD,
    RUN_JSON,
    TASKS,
    FoldRef,
    JointImportance,
    Metrics,
    MetricsRun,
    RunManifest,
    Task,
    is_folds_run,
    read_run_manifest,
    render_report,
)

__all__ = ["IMPORTANCE_WINDOWS", "evaluate_run"]

#: Test windows (evenly spaced over the test side) that joint importance averages over.
IMPORTANCE_WINDOWS = 256

Progress = Callable[[str], None]
_M = TypeVar("_M", bound=torch.nn.Module)


def _blocks(pred: np.ndarray, true: np.ndarray, act: np.ndarray, event: np.ndarray | None) -> dict[str, Any]:
    m = trajectory_metrics(pred, true, act, event)
    return {k: v.to_dict() for k, v in m.items()}


def _load(
    task: str, path: Path, split: Split, shash: str
) -> tuple[ModelsConfig, dict[str, torch.nn.Module], dict[str, Any]]:
    layout = split_layout(split)
    meta = check_checkpoint(path, layout, kind=task, split_hash=shash)
    training_state(path, meta)  # progress, log and seed of the right types
    if "config" not in meta:
        raise RunError("checkpoint has no config", path=path)
    try:
        cfg = saved_config(meta["config"])  # an earlier version's too
    except ValueError as e:
        raise RunError(f"checkpoint has no valid config ({validation_summary(e)})", path=path) from None
    seed = check_seed(meta["seed"], "checkpoint seed", path=path)
    check_model_size(task, layout, cfg, config_path=path)  # before its weights are allocated
    ck = read_checkpoint(path)  # every tensor finite
    if task == "trajectory":
        svae, lc = build_trajectory(layout, cfg, seed)
        modules: dict[str, torch.nn.Module] = {"svae": svae, "lc": lc}
    elif task == "rot":
        modules = {"rot": build_rot(layout, cfg, seed)}
    else:
        modules = {"timing": build_timing(layout, cfg, seed)}
    for name, mod in modules.items():
        try:
            mod.load_state_dict(ck.module_state(name), strict=True)
        except RuntimeError as e:
            raise RunError(f"weights of {name!r} do not fit the model ({e})", path=path) from None
        mod.eval()
    return cfg, modules, ck.meta


def _module(modules: dict[str, torch.nn.Module], name: str, kind: type[_M]) -> _M:
    """``modules[name]`` (as :func:`_load` built it), checked to be a ``kind``."""
    m = modules[name]
    if not isinstance(m, kind):
        raise TypeError(f"module {name!r} is a {type(m).__name__}, not a {kind.__name__}")
    return m


def _progress(task: str, meta: dict[str, Any], cfg: ModelsConfig) -> dict[str, Any]:
    (stage, epoch, _), log = training_state(Path(), meta)  # checked in _load
    done, total = len(log), task_epochs(task, cfg)
    return {"stage": stage, "epoch": epoch, "epochs": total, "done": done, "complete": done >= total}


def _palm_tracks(split: Split, takes: list[str], dataset: Dataset | None) -> tuple[dict[str, np.ndarray], str]:
    """``{take_id: (F, 2, 3)}`` world positions of the primary's (left, right) palm."""
    arr = split.arrays("test")
    ranges = {t.take_id: (t.row_start, t.row_start + t.n_frames) for t in split.manifest.test.takes}
    if dataset is not None:
        out = {}
        for take in takes:
            rec = next(e.take for e in dataset.manifest.takes if e.take.take_id == take)
            actor = next(a.name for a in rec.actors if a.role == "primary")
            names = dataset.skeleton(take, actor).joint_names
            pos = dataset.positions(take, actor).astype(np.float64)
            out[take] = np.stack([0.5 * (pos[:, names.index(PALM_JOINTS[s][0])]
                                         + pos[:, names.index(PALM_JOINTS[s][1])])
                                  for s in ("Left", "Right")], axis=1)
        return out, "the dataset (midpoint of Hand and Middle1)"
    joints = split.manifest.options.joints
    if "LeftHand" not in joints or "RightHand" not in joints:
        return {}, "unavailable (no dataset beside the split and no Hand joints in its features)"
    j = [joints.index("LeftHand"), joints.index("RightHand")]
    out = {}
    for take in takes:
        a, b = ranges[take]
        out[take] = np.asarray(arr.human[a:b][:, j, :3], dtype=np.float64)
    return out, "the split's Hand joints (no dataset beside the split; the palm is a few cm further)"


def _evaluate_trajectory(split: Split, cfg: ModelsConfig, svae: SVAE, lc: LatentController,
                         dataset: Dataset | None, device: str, say: Progress) -> dict[str, Any]:
    T = cfg.common.T
    ev = split.events("test").reset_index(drop=True)
    keep = ev["t_on"].to_numpy() >= T
    evk = ev[keep].reset_index(drop=True)
    if not len(evk):
        raise RunError(f"no test event has {T} frames of history before its onset", path=split.path)
    row_on = evk["row_on"].to_numpy(dtype=np.int64)
    n_full = (evk["t_end"] - evk["t_on"]).to_numpy(dtype=np.int64)
    horizon = cfg.svae.eval.ar_horizon
    n = np.minimum(n_full, horizon) if horizon is not None else n_full
    lengths = [int(x) for x in n]
    arr = split.arrays("test")
    robot = np.asarray(arr.robot, dtype=np.float64)
    rows_t = np.concatenate([r + np.arange(k) for r, k in zip(row_on, lengths, strict=True)])
    truth = robot[rows_t]
    act = np.concatenate([[a] * k for a, k in zip(evk["activity_id"].astype(str), lengths, strict=True)])
    eid = np.concatenate([[i] * k for i, k in enumerate(lengths)])
    src = SplitEventSource(split, "test", row_on - 1)
    non_ar: dict[str, Any] = {}
    ar: dict[str, Any] = {}
    for latent in cfg.svae.eval.latent:
        say(f"trajectory: {latent} non-AR")
        p = predict_events(svae, lc, src, lengths, autoregressive=False, latent=latent, device=device)
        non_ar[latent] = _blocks(np.concatenate([x.numpy() for x in p]), truth, act, eid)
        say(f"trajectory: {latent} AR")
        p = predict_events(svae, lc, src, lengths, autoregressive=True, latent=latent, device=device)
        ar[latent] = _blocks(np.concatenate([x.numpy() for x in p]), truth, act, eid)
    non_ar["copy_last"] = _blocks(bl.copy_last(robot, rows_t), truth, act, eid)
    non_ar["const_vel"] = _blocks(bl.const_velocity(robot, rows_t), truth, act, eid)
    ar["hold"] = _blocks(np.concatenate([bl.hold(robot, int(r), k) for r, k in zip(row_on, lengths, strict=True)]),
                         truth, act, eid)

    # the Kalman baseline, triggered at the ground-truth onset (spec §7 (a))
    say("trajectory: Kalman baseline")
    b = cfg.baseline
    dt = 1.0 / cfg.common.fps
    palms, palm_source = _palm_tracks(split, sorted(set(evk["take_id"])), dataset)
    if palms:
        tr = split.arrays("train")
        idle = np.flatnonzero(np.asarray(tr.state) == 0)
        c = np.asarray(tr.canon[idle], dtype=np.float64)
        rest_c = to_canonical_points(np.asarray(tr.robot[idle], dtype=np.float64), c[:, :3], c[:, 3]).mean(axis=0)
        kf = bl.cv_kalman_matrices(dt, b.kf.sigma_a, b.kf.sigma_m, b.kf.q_model)
        starts = {t.take_id: t.row_start for t in split.manifest.test.takes}
        paths = []
        for i, e in evk.iterrows():
            r0 = int(e["row_on"]) - 1
            c0 = np.asarray(arr.canon[r0], dtype=np.float64)
            rest = to_world_points(rest_c, c0[:3], c0[3])
            palm = palms[e["take_id"]][:, 0 if e["active_hand"] == "Left" else 1]
            path = bl.baseline_event_path(
                robot[r0], palm, int(e["t_on"]), int(e["t_tr"]), int(e["t_end"]), rest, dt=dt, k_pred=b.k_pred,
                stop=b.stop_distance, v_max=b.v_max, kalman=kf, history=T,
            )
            if int(e["row_on"]) - starts[e["take_id"]] != int(e["t_on"]):
                raise SplitError(f"event {int(e['event'])}: row_on {int(e['row_on'])} is not frame t_on "
                                 f"{int(e['t_on'])} of take {e['take_id']}", path=split.path / events_file("test"))
            paths.append(path[: lengths[int(i)]])
        ar["kalman"] = _blocks(np.concatenate(paths), truth, act, eid)
    out: dict[str, Any] = {
        "n_events": int(len(evk)), "n_events_skipped": int((~keep).sum()), "n_frames": int(len(rows_t)),
        "ar_horizon": horizon, "non_ar": non_ar, "ar": ar,
        "kalman": {"palm_source": palm_source, "k_pred": b.k_pred, "stop_distance": b.stop_distance,
                   "v_max": b.v_max, "sigma_a": b.kf.sigma_a, "sigma_m": b.kf.sigma_m, "q_model": b.kf.q_model},
    }
    if cfg.svae.eval.frames == "all":
        say("trajectory: every test window, non-AR")
        tsrc = SplitTrajectorySource(split, "test")
        rows_o = np.asarray(split.task_rows("trajectory", "test"), dtype=np.int64)
        w_act = split.windows("test", "trajectory")["activity_id"].astype(str).to_numpy()
        t_all = robot[rows_o + 1]
        every: dict[str, Any] = {}
        for latent in cfg.svae.eval.latent:
            preds = [predict_trajectory(svae, lc, tsrc, idx, 1, autoregressive=False, latent=latent,
                                        device=device)[:, 0].numpy()
                     for idx in torch.arange(len(tsrc)).split(512)]
            every[latent] = _blocks(np.concatenate(preds), t_all, w_act, None)
        out["all_frames_non_ar"] = {
            **every,
            "copy_last": _blocks(robot[rows_o], t_all, w_act, None),
            "const_vel": _blocks(2 * robot[rows_o] - robot[rows_o - 1], t_all, w_act, None),
        }
    return out


def _rot_block(pred: np.ndarray, true: np.ndarray, act: np.ndarray) -> dict[str, Any]:
    return {k: v.to_dict() for k, v in rot_metrics(pred, true, act, up_axis="y").items()}


_ROT_COLS = [f"rot_p_{a}" for a in "xyz"] + [f"rot_q_{a}" for a in "xyz"]


def _evaluate_rot(split: Split, cfg: ModelsConfig, model: RotCVAE, seed: int, device: str) -> dict[str, Any]:
    w = split.windows("test", "rot")
    truth = w[_ROT_COLS].to_numpy(dtype=np.float64)  # canonical at each window's t_o, metres
    act = w["activity_id"].astype(str).to_numpy()
    gen = torch.Generator().manual_seed(seed) if cfg.rot.test_z == "sample" else None
    pred = predict_rot(model, SplitWindowSource(split, "test", "rot"), generator=gen, device=device).double().numpy()
    pred[:, :3] = split.denormalize("rot.p", pred[:, :3])
    mean = bl.train_mean_rot(split.windows("train", "rot")[_ROT_COLS].to_numpy(dtype=np.float64))
    const = np.repeat(mean[None], len(w), axis=0)
    ev = split.events("test").set_index("event")
    onset = (w["frame"].to_numpy() == ev.loc[w["event"].to_numpy(), "t_on"].to_numpy())
    at_onset = {}
    if onset.any():
        at_onset = {"model": _rot_block(pred[onset], truth[onset], act[onset]),
                    "train_mean": _rot_block(const[onset], truth[onset], act[onset])}
    return {"n_windows": int(len(w)), "n_onset_windows": int(onset.sum()), "test_z": cfg.rot.test_z,
            "model": _rot_block(pred, truth, act), "train_mean": _rot_block(const, truth, act), "at_onset": at_onset}


@torch.no_grad()
def _timing_probs(split: Split, model: TimingClassifier, rows: np.ndarray, device: str) -> np.ndarray:
    out = []
    for i in range(0, len(rows), 1024):
        b = split.batch_at("timing", "test", rows[i : i + 1024])
        x = torch.from_numpy(b["human"]).reshape(len(b["human"]), -1).to(device)
        out.append(model.predict_proba(x).cpu().double().numpy())
    return np.concatenate(out) if out else np.zeros(0)


def _evaluate_timing(split: Split, cfg: ModelsConfig, model: TimingClassifier, device: str) -> dict[str, Any]:
    T = cfg.common.T
    tc = cfg.timing
    ev = split.events("test")
    maj = bl.majority_class(split.windows("train", "timing")["timing_label"].to_numpy())
    traces, const = [], []
    n_frames = 0
    for st in split.manifest.test.takes:
        if st.n_frames < T:
            continue
        # frame f of the trace is take frame f + T - 1: the first frame with a whole window
        rows = st.row_start + np.arange(T - 1, st.n_frames)
        prob = _timing_probs(split, model, rows, device)
        labels = np.zeros(len(rows), dtype=np.int64)
        events = []
        for e in ev[ev["take_id"] == st.take_id].itertuples():
            s = T - 1
            labels[max(e.t_on - s, 0) : max(e.t_tr + 1 - s, 0)] = 1
            if e.t_on >= s:
                events.append(Event(int(e.t_on - s), int(e.t_tr - s), int(e.t_end - s)))
        act = str(st.activity_id)
        traces.append(TimingTrace(act, prob, labels, tuple(events)))
        const.append(TimingTrace(act, np.full(len(rows), float(maj)), labels, tuple(events)))
        n_frames += len(rows)
    def metrics(tr: list[TimingTrace]) -> dict[str, Any]:
        return timing_metrics(tr, threshold=tc.threshold, tol=tc.tol_frames, T=T, fps=cfg.common.fps,
                              debounce=tc.debounce)

    return {"threshold": tc.threshold, "tol_frames": tc.tol_frames, "debounce": tc.debounce, "n_frames": n_frames,
            "majority_class": maj, "model": metrics(traces), "majority": metrics(const)}


def _windows(count: int) -> torch.Tensor:
    """Up to ``IMPORTANCE_WINDOWS`` indices evenly spaced over ``count`` windows."""
    n = min(IMPORTANCE_WINDOWS, count)
    return torch.from_numpy(np.unique(np.linspace(0, count - 1, n).round().astype(np.int64)))


def _importance(task: Task, split: Split, cfg: ModelsConfig, modules: dict[str, torch.nn.Module]) -> dict[str, Any]:
    names = list(split.manifest.options.joints)
    for m in modules.values():
        m.cpu()
    if task == "trajectory":
        tsrc = SplitTrajectorySource(split, "test")
        idx = _windows(len(tsrc))
        b = tsrc.batch(idx, 0, None)
        fn = svae_output(_module(modules, "svae", SVAE), _module(modules, "lc", LatentController),
                         through_lc=cfg.importance.svae_through_lc)
        ji = joint_importance(fn, b["past_human"], names, {"robot": b["past_robot"], "state": b["state"]})
        output = ("SVAE next end-effector position (3), "
                  + ("through the LC" if cfg.importance.svae_through_lc else "z fixed"))
    elif task == "rot":
        src = SplitWindowSource(split, "test", task)
        idx = _windows(len(src))
        b = src.batch(idx)
        ji = joint_importance(rot_output(_module(modules, "rot", RotCVAE)), b["human"], names, {"robot": b["robot"]})
        output = "ROT [p, q] (6), z = 0"
    else:
        src = SplitWindowSource(split, "test", task)
        idx = _windows(len(src))
        b = src.batch(idx)
        ji = joint_importance(timing_output(_module(modules, "timing", TimingClassifier), cfg.importance.output),
                              b["human"], names)
        output = f"timing {cfg.importance.output} (1)"
    return JointImportance(output=output, n_windows=len(idx), **ji).model_dump()


def evaluate_run(
    run: str | Path,
    split: str | Path | Split | None = None,
    *,
    dataset: str | Path | Dataset | None = None,
    device: str = "cpu",
    progress: Progress | None = None,
) -> Metrics:
    """Evaluate the run folder ``run`` on the test side of ``split`` (default: the run's own),
    write ``metrics.json`` and ``report.md`` into it (replacing earlier ones) and return the metrics.

    ``dataset``: the converted dataset of the split, for the palm track of the Kalman baseline
    (default: the one the split sits in, if any), read under its shared lock. Raises, before any
    evaluation: ``RunError`` (not a run; a task of run.json without its checkpoint; a stale
    run; another process writing the run; a seed out of range), ``CheckpointError`` /
    ``CheckpointLayoutError`` (not a checkpoint; another layout or split; NaN or infinite
    tensors), ``SplitError`` (the split lacks test windows, its rows leave its arrays; a stale
    split), ``SplitMismatchError`` (``dataset`` is not the split's), ``DatasetLockedError``
    (the dataset is being written).
    """
    say = progress or (lambda _msg: None)
    run = Path(run)
    if is_folds_run(run):
        raise RunError(f"holds the runs of a split's folds ({FOLDS_JSON}); evaluate them with "
                       "hands_data.models.folds.evaluate_folds (the CLI's evaluate does)", path=run)
    read_run_manifest(run)  # not a run: refused before its lock makes anything there
    device = check_device(device)
    with run_lock(run, "evaluate"):
        man = read_run_manifest(run)  # again: the folder is ours now
        check_seed(man.seed, f"{RUN_JSON}: seed", path=run)
        status = output_status(run)
        if status is not None and status.stale:
            raise RunError(f"is stale: it was trained when the dataset.json of {status.dataset} had sha256 "
                           f"{(status.marker.manifest_sha256 or '?')[:12]}…, which is now "
                           f"{(status.current_sha256 or '?')[:12]}…; "
                           "make a split of the dataset as it is now and train again", path=run)
        given = split if isinstance(split, Split) else None
        split_path = split.path if isinstance(split, Split) else Path(split if split is not None else man.split.path)
        if isinstance(dataset, Dataset):
            ds_path: Path | None = dataset.root
        elif dataset is not None:
            ds_path = Path(dataset)
        else:
            ds_path = (given or open_split(split_path, check_dataset=False)).dataset_path
        with ExitStack() as stack:
            ds = stack.enter_context(reading_dataset(ds_path, "evaluate")) if ds_path is not None else None
            # the split opened again under the dataset's lock: the dataset.json compared is the one read
            sp = given or open_split(split_path, dataset=ds, check_dataset=False)
            recorded = sp.manifest.dataset.manifest_sha256
            if ds is not None and ds.manifest_sha256 != recorded:
                if dataset is not None:  # its palm tracks would be another take's
                    raise SplitMismatchError(sp.path / SPLIT_JSON, ds.root, recorded, ds.manifest_sha256)
                raise StaleSplitError(sp.path / SPLIT_JSON, recorded, ds.manifest_sha256)
            return _evaluate_locked(run, man, sp, ds, device, say)


def _evaluate_locked(run: Path, man: RunManifest, sp: Split, ds: Dataset | None, device: str, say: Progress) -> Metrics:
    shash = split_hash(sp)
    missing = [t for t in TASKS if t in man.tasks and not os.path.lexists(run / CHECKPOINTS[t])]
    if missing:
        names = ", ".join(CHECKPOINTS[t] for t in missing)
        raise RunError(f"{RUN_JSON} lists {', '.join(missing)}, but there is no {names}: the run was interrupted "
                       "before it was trained, or the file was removed; resume it (train-reference --resume) "
                       "to train it", path=run)
    tasks = [t for t in TASKS if t in man.tasks]
    if not tasks:
        raise RunError("has no checkpoint to evaluate; train it first", path=run)
    loaded = {}
    for t in tasks:  # every check before any evaluation
        cfg, modules, meta = _load(t, run / CHECKPOINTS[t], sp, shash)
        check_split_for(sp, t, cfg, side="test")
        loaded[t] = (cfg, modules, meta)
    apply_threads(loaded[tasks[0]][0])
    body: dict[str, Any] = {"progress": {}, "importance": {}, "notes": []}
    for t in tasks:
        cfg, modules, meta = loaded[t]
        for m in modules.values():
            m.to(device)
        body["progress"][t] = _progress(t, meta, cfg)
        say(f"{t}: evaluating")
        if t == "trajectory":
            body["trajectory"] = _evaluate_trajectory(sp, cfg, _module(modules, "svae", SVAE),
                                                      _module(modules, "lc", LatentController), ds, device, say)
        elif t == "rot":
            body["rot"] = _evaluate_rot(sp, cfg, _module(modules, "rot", RotCVAE), man.seed, device)
        else:
            body["timing"] = _evaluate_timing(sp, cfg, _module(modules, "timing", TimingClassifier), device)
        say(f"{t}: joint importance")
        body["importance"][t] = _importance(t, sp, cfg, modules)
    if sp.path.resolve() != Path(man.split.path):
        body["notes"].append(f"evaluated on {sp.path} (the same split.json as the training split {man.split.path})")
    # what the run is beside the paper's: its config (run.json) and epochs per model (the checkpoints' logs)
    trained: dict[str, int] = {}
    for t in tasks:
        for rec in training_state(run / CHECKPOINTS[t], loaded[t][2])[1]:
            trained[rec.model] = trained.get(rec.model, 0) + 1
    fold = sp.manifest.fold
    metrics = Metrics(
        tool_version=__version__,
        run=MetricsRun(seed=man.seed, split_name=sp.manifest.name, split_sha256=shash,
                       dataset_manifest_sha256=sp.manifest.dataset.manifest_sha256,
                       test_participants=list(sp.manifest.test.participants), tasks=tasks, device=device,
                       fold=FoldRef(index=fold.index, count=fold.count) if fold is not None else None),
        paper={k: paper_column(k) for k in PAPER.__dataclass_fields__ if k != "per_activity"},
        versus_paper=versus_paper(loaded[tasks[0]][0], man.config_source, tasks, trained),
        **body,
    )
    atomic_write_text(run / METRICS_JSON, metrics.model_dump_json(indent=2) + "\n")
    atomic_write_text(run / REPORT_MD, render_report(metrics))
    return metrics

