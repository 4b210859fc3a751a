"""Benchmark: training throughput on a real split, and the wall time of a paper-config epoch.

Unlike ``bench_models.py`` (random tensors), every update here reads its batch from a split of
the full synthetic dataset through the sources ``train-reference`` uses (memory-mapped arrays,
canonicalised and z-scored per batch), so the figures include the data path.

* Throughput (windows/s = batch x updates / seconds) per model and config: ``smoke`` on a
  ``T = 5, l = 3`` split, ``paper`` on the ``T = 25, l = 10`` split; ``svae`` = stage-1 updates
  (rollouts of ``l`` steps, one update per step, scheduled sampling p = 0.5), ``lc-kl`` = the
  KL-only stage-2 update, ``lc`` = stage-2 KL + reconstruction rollouts, ``rot``, ``timing``;
  ``data`` = building the trajectory batch alone. ``--updates`` updates per timing, after one
  warm-up batch, ``--repeat`` timings: min and median.
* Paper epoch on the full split (all training windows, stride 1): the ROT and timing epochs are
  run whole (``--repeat`` times); an SVAE stage-1 epoch (``floor(W / B) * l`` updates) and the
  two kinds of LC epoch (``floor(W / B)`` KL-only updates, ``floor(W / B) * l`` KL + rec updates)
  are estimated from the median update time of the throughput runs, multiplied by the updates
  per epoch (stated in the output).

Usage (the splits are made once into ``--root`` and reused):

    .venv/bin/python benchmarks/bench_train.py --dataset data/ds-full \\
        --root data/splits-full [--repeat 3] [--updates 20] [--threads 1]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import torch

from hands_data.models.config import ModelsConfig, preset
from hands_data.models.data import SplitTrajectorySource, SplitWindowSource, split_layout
from hands_data.models.training import (
    RunSpec,
    adam,
    build_rot,
    build_timing,
    build_trajectory,
    epoch_batches,
    freeze,
    lc_step,
    rollout_train,
    rot_step,
    svae_step,
    timing_step,
    train_rot,
    train_timing,
)
from hands_data.split import Split, make_split, open_split


def _time(fn: Callable[[], int], repeat: int) -> list[float]:
    """Seconds per update of ``fn`` (which returns the updates it made), ``repeat`` times."""
    out = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        n = fn()
        out.append((time.perf_counter() - t0) / n)
    return out


def _throughput(sp: Split, cfg: ModelsConfig, updates: int, repeat: int) -> dict[str, list[float]]:
    """Seconds per update, per model."""
    lay = split_layout(sp)
    B, L = cfg.common.batch, cfg.svae.l
    gen = torch.Generator().manual_seed(0)
    traj = SplitTrajectorySource(sp, "train")
    rot_src, tim_src = SplitWindowSource(sp, "train", "rot"), SplitWindowSource(sp, "train", "timing")
    svae, lc = build_trajectory(lay, cfg, 0)
    opt = adam(svae, 1e-4)
    n_roll = max(1, updates // L)

    def svae_updates() -> int:
        for idx in epoch_batches(len(traj), B, gen)[:n_roll]:
            rollout_train(traj, idx, L, 0.5, gen, lambda b: svae_step(svae, opt, b, 0.1, gen))
        return n_roll * L

    def data_only() -> int:
        for idx in epoch_batches(len(traj), B, gen)[:updates]:
            traj.batch(idx, 0, None)
        return updates

    res = {"data": _time(data_only, repeat)}
    svae_updates()  # warm-up
    res["svae"] = _time(svae_updates, repeat)
    svae_frozen = svae
    freeze(svae_frozen)
    opt2 = adam(lc, 1e-4)

    def lc_kl() -> int:
        for idx in epoch_batches(len(traj), B, gen)[:updates]:
            lc_step(svae_frozen, lc, opt2, traj.batch(idx, 0, None), with_rec=False, generator=gen)
        return updates

    def lc_rec() -> int:
        for idx in epoch_batches(len(traj), B, gen)[:n_roll]:
            rollout_train(traj, idx, L, 1.0, gen,
                          lambda b: lc_step(svae_frozen, lc, opt2, b, with_rec=True, generator=gen))
        return n_roll * L

    lc_kl()
    res["lc-kl"] = _time(lc_kl, repeat)
    res["lc"] = _time(lc_rec, repeat)
    rot, tim = build_rot(lay, cfg, 0), build_timing(lay, cfg, 0)
    o_r, o_t = adam(rot, 1e-4), adam(tim, 1e-3)

    def rot_updates() -> int:
        for idx in epoch_batches(len(rot_src), B, gen)[:updates]:
            rot_step(rot, o_r, rot_src.batch(idx), 0.1, gen)
        return min(updates, len(rot_src) // B)

    def tim_updates() -> int:
        for idx in epoch_batches(len(tim_src), B, gen)[:updates]:
            timing_step(tim, o_t, tim_src.batch(idx))
        return min(updates, len(tim_src) // B)

    rot_updates()
    res["rot"] = _time(rot_updates, repeat)
    tim_updates()
    res["timing"] = _time(tim_updates, repeat)
    return res


def _whole_epoch(sp: Split, cfg: ModelsConfig, task: str, repeat: int) -> list[float]:
    lay = split_layout(sp)
    one = cfg.model_copy(update={task: getattr(cfg, task).model_copy(update={"epochs": 1})})
    out = []
    for _ in range(repeat):
        spec = RunSpec(one, lay, seed=0)
        t0 = time.perf_counter()
        if task == "rot":
            train_rot(build_rot(lay, one, 0), SplitWindowSource(sp, "train", "rot"), spec)
        else:
            train_timing(build_timing(lay, one, 0), SplitWindowSource(sp, "train", "timing"), spec)
        out.append(time.perf_counter() - t0)
    return out


def _fmt(xs: list[float], scale: float = 1.0, digits: int = 0) -> str:
    return f"{min(xs) * scale:.{digits}f} / {statistics.median(xs) * scale:.{digits}f}"


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--root", required=True)
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--updates", type=int, default=20)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--no-epochs", action="store_true", help="skip the whole ROT and timing epochs")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)

    splits = {
        "smoke": make_split(args.dataset, "bench-t5", root=args.root, window=5, rollout=3, materialize=True).path,
        "paper": make_split(args.dataset, "full", root=args.root, window=25, rollout=10, materialize=True).path,
    }
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s); min / median of {args.repeat} timings "
          f"of {args.updates} updates; windows/s = batch / seconds per update")
    per_update: dict[str, dict[str, list[float]]] = {}
    for name, path in splits.items():
        sp = open_split(path)
        cfg = preset(name)
        B = cfg.common.batch
        res = _throughput(sp, cfg, args.updates, args.repeat)
        per_update[name] = res
        w = sp.manifest.train.windows
        print(f"\n{name} (B {B}, T {sp.manifest.options.window}, l {cfg.svae.l}; train windows {w})")
        print("model    windows/s (max / median)   ms per update (min / median)")
        for model, xs in res.items():
            wps = [B / x for x in xs]
            print(f"{model:8s} {max(wps):8.0f} / {statistics.median(wps):<8.0f}       {_fmt(xs, 1000, 1)}")

    sp = open_split(splits["paper"])
    cfg = preset("paper")
    B, L = cfg.common.batch, cfg.svae.l
    W = sp.manifest.train.windows
    res = per_update["paper"]
    n1 = (W["trajectory"] // B) * L
    print(f"\npaper-config epoch on the full split ({W['trajectory']} trajectory, {W['rot']} rot, "
          f"{W['timing']} timing training windows):")
    for label, key, n in (("SVAE stage 1", "svae", n1), ("LC stage 2, KL only", "lc-kl", W["trajectory"] // B),
                          ("LC stage 2, KL + rec", "lc", n1)):
        xs = res[key]
        print(f"  {label}: {n} updates x {_fmt(xs, 1000, 1)} ms = "
              f"{_fmt([x * n for x in xs], 1 / 60, 1)} min (estimate)")
    if not args.no_epochs:
        for task in ("rot", "timing"):
            xs = _whole_epoch(sp, cfg, task, args.repeat)
            print(f"  {task}: one whole epoch {_fmt(xs, 1, 1)} s (measured)")
    s1, s2 = cfg.svae.stage1.epochs, cfg.svae.stage2
    total = (n1 * statistics.median(res["svae"]) * s1
             + (W["trajectory"] // B) * statistics.median(res["lc-kl"]) * s2.kl_only
             + n1 * statistics.median(res["lc"]) * (s2.epochs - s2.kl_only))
    print(f"  whole SVAE + LC schedule ({s1} + {s2.epochs} epochs) at the median: {total / 3600:.1f} h (estimate)")


if __name__ == "__main__":
    main()
