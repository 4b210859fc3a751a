"""Benchmark: training throughput (windows/s) of the reference models, smoke and paper sizes.

For each config (``smoke``, ``paper``), thread count (1 and 2 by default) and model, times one
optimiser step on random tensors of the spec's shapes (J = 29, T = 25: ``c`` = 6600 floats,
encoder window 13200) at the config's batch size:

* ``svae``: a stage-1 step (encoder + mixture-of-experts decoder, output blending);
* ``svae-weight``: the same with MVAE's literal weight blending (paper size only, for the ratio);
* ``lc``: a stage-2 KL + reconstruction step (frozen SVAE, LC trained);
* ``rot``: a ROT CVAE step; ``timing``: a timing classifier step;
* ``source``: building one batch with the reference ``TakeTrajectorySource`` (numpy
  canonicalisation + z-score, no model), for scale.

A step processes ``batch`` windows, so windows/s = batch / step time. Each figure is the min and
the median over ``--repeat`` timings of ``--steps`` steps, after one warm-up step. With
``--dataset DS`` (a converted dataset, e.g. the full synthetic one) it also estimates the wall
time of one paper-config epoch per model from the dataset's frame and handover counts (an
estimate from the measured step time: the split's windows are not used). Usage:

    .venv/bin/python benchmarks/bench_models.py [--threads 1 2] [--repeat 5] [--dataset DS]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable

import numpy as np
import torch

from hands_data.models.config import ModelsConfig, preset
from hands_data.models.layout import FeatureLayout
from hands_data.models.sources import NormStats, TakeArrays, TakeTrajectorySource
from hands_data.models.svae import SVAE
from hands_data.models.training import (
    adam,
    build_rot,
    build_timing,
    build_trajectory,
    freeze,
    lc_step,
    rot_step,
    svae_step,
    timing_step,
)

J, T = 29, 25
LAYOUT = FeatureLayout(tuple(f"joint{i}" for i in range(J)), T)


def _batch(B: int, gen: torch.Generator) -> dict[str, torch.Tensor]:
    r = lambda *s: torch.randn(*s, generator=gen)  # noqa: E731
    return {
        "past_human": r(B, T, J, 9), "past_robot": r(B, T, 3), "future_human": r(B, T, J, 9),
        "future_robot": r(B, T, 3), "state": torch.randint(0, 3, (B,), generator=gen),
        "target": r(B, 3), "human": r(B, T, J, 9), "robot": r(B, T, 3), "label": (r(B) > 0).float(),
    }


def _steppers(cfg: ModelsConfig, B: int) -> dict[str, Callable[[], None]]:
    gen = torch.Generator().manual_seed(0)
    b = _batch(B, gen)
    b["target6"] = torch.randn(B, 6, generator=gen)
    svae, lc = build_trajectory(LAYOUT, cfg, 0)
    opt_s = adam(svae, 1e-4)
    frozen, lc2 = build_trajectory(LAYOUT, cfg, 1)
    freeze(frozen)
    opt_lc = adam(lc2, 1e-4)
    rot = build_rot(LAYOUT, cfg, 0)
    opt_r = adam(rot, 1e-4)
    tim = build_timing(LAYOUT, cfg, 0)
    opt_t = adam(tim, 1e-3)
    rb = {"human": b["human"], "robot": b["robot"], "target": b["target6"]}
    out = {
        "svae": lambda: svae_step(svae, opt_s, b, 0.1, gen) and None,
        "lc": lambda: lc_step(frozen, lc2, opt_lc, b, with_rec=True, generator=gen) and None,
        "rot": lambda: rot_step(rot, opt_r, rb, 0.1, gen) and None,
        "timing": lambda: timing_step(tim, opt_t, b) and None,
    }
    if cfg.svae.hidden >= 256:
        torch.manual_seed(0)
        weight = SVAE(LAYOUT, cfg.svae.model_copy(update={"blend": "weight"}))
        opt_w = adam(weight, 1e-4)
        out["svae-weight"] = lambda: svae_step(weight, opt_w, b, 0.1, gen) and None
    src = _source(cfg.svae.l)
    idx = torch.arange(B)
    out["source"] = lambda: src.batch(idx, 0, None) and None
    return out


def _source(rollout: int) -> TakeTrajectorySource:
    rng = np.random.default_rng(0)
    n = 1200  # a 48 s take
    take = TakeArrays(
        human=rng.normal(size=(n, J, 9)), robot=rng.normal(size=(n, 3)),
        state=rng.integers(0, 3, n), origin=rng.normal(size=(n, 3)), yaw=rng.uniform(-3, 3, n),
    )
    stats = NormStats(np.zeros((J, 9)), np.ones((J, 9)), np.zeros(3), np.ones(3))
    return TakeTrajectorySource(LAYOUT, [take], stats, rollout=rollout)


def _time(fn: Callable[[], None], steps: int, repeat: int) -> list[float]:
    fn()  # warm-up
    times = []
    for _ in range(repeat):
        t0 = time.perf_counter()
        for _ in range(steps):
            fn()
        times.append((time.perf_counter() - t0) / steps)
    return times


def _epoch_estimates(dataset: str, step_s: dict[str, float], cfg: ModelsConfig) -> None:
    from hands_data.store.dataset import open_dataset

    ds = open_dataset(dataset)
    takes, hov = ds.takes(), ds.handovers()
    n = takes["n_frames"].to_numpy()
    l, B = cfg.svae.l, cfg.common.batch  # noqa: E741
    starts = int(np.clip(n - 2 * T - (l - 1) + 1, 0, None).sum())  # SVAE training starts, all takes
    timing_w = int(np.clip(n - T + 1, 0, None).sum())
    rot_w = int((hov["transfer_frame"] - hov["start_frame"]).clip(lower=0).sum())
    print(f"\nEpoch estimates for {dataset} ({len(takes)} takes, {int(n.sum())} frames, {len(hov)} handovers;"
          " all takes counted, a split trains on about 2/3 of them):")
    rows = [
        ("svae stage 1", starts // B * l, step_s["svae"]),
        ("lc stage 2 (KL + rec)", starts // B * l, step_s["lc"]),
        ("rot", rot_w // B, step_s["rot"]),
        ("timing", timing_w // B, step_s["timing"]),
    ]
    for name, updates, s in rows:
        print(f"  {name:<22} {updates:>7} updates x {s * 1e3:7.1f} ms = {updates * s:8.1f} s per epoch")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--threads", type=int, nargs="+", default=[1, 2])
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--steps", type=int, default=3)
    ap.add_argument("--configs", nargs="+", default=["smoke", "paper"])
    ap.add_argument("--dataset", default=None, help="a converted dataset for the paper-epoch estimate")
    args = ap.parse_args()
    print(f"torch {torch.__version__}, J={J}, T={T}; min / median of {args.repeat} x {args.steps} steps")
    print(f"{'config':<7}{'thr':>4}  {'model':<12}{'batch':>6}"
          f"{'ms/step min':>13}{'med':>9}{'windows/s max':>15}{'med':>9}")
    paper_1thread: dict[str, float] = {}
    for name in args.configs:
        cfg = preset(name)
        B = cfg.common.batch
        for threads in args.threads:
            torch.set_num_threads(threads)
            for model, fn in _steppers(cfg, B).items():
                ts = _time(fn, args.steps, args.repeat)
                lo, med = min(ts), statistics.median(ts)
                print(f"{name:<7}{threads:>4}  {model:<12}{B:>6}"
                      f"{lo * 1e3:>13.2f}{med * 1e3:>9.2f}{B / lo:>15.0f}{B / med:>9.0f}")
                if name == "paper" and threads == args.threads[0]:
                    paper_1thread[model] = med
    if "svae-weight" in paper_1thread:
        print(f"\npaper svae step, weight blend / output blend: "
              f"{paper_1thread['svae-weight'] / paper_1thread['svae']:.1f}x")
    if args.dataset and paper_1thread:
        _epoch_estimates(args.dataset, paper_1thread, preset("paper"))


if __name__ == "__main__":
    main()
