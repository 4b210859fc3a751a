"""Benchmark: the training data path (numpy on the host vs built on the device), the model-only
and the full update, FLOPs per update, and the paper schedule's estimated time on one GPU.

Every figure reads a split of the full synthetic dataset (``hands-data synth`` at its default
size, converted): ``smoke`` on a ``T = 5, l = 3`` split, ``paper`` on the ``T = 25, l = 10``
split (both stride 1, ``--materialize``, made into ``--root`` once and reused), with the preset's
models and batch. On this machine's CPU, ``--threads`` threads (default 1):

* **data path, ms per update (measured)**: what an SVAE stage-1 update spends on its batch, as
  one rollout of ``l`` steps does it with no model in between: ``seed_history``, then per step
  the batch, the map of the step's output back to the world and the history update.
  ``numpy`` is the path before (``SplitTrajectorySource``: numpy on the host, the prediction
  copied back, both frames mapped); ``device`` the path now (``DeviceTrajectorySource``, float64
  arithmetic, the default: the fused kernel where ``torch.compile`` builds it, the line says
  which), ``device-eager`` the same without the fused kernel (``fuse=False``), ``device-f32``
  the float32 option. They run interleaved in the same process, ``--repeat`` times over
  ``--rollouts`` batches of starts; min / median and the ratio of the medians. ROT and timing:
  one batch of windows, ``SplitWindowSource`` vs ``DeviceWindowSource`` (its default kernel).
* **model-only, ms per update (measured)**: the optimiser step on one pre-built batch (SVAE
  stage 1, LC stage 2 with reconstruction, ROT, timing); **full update (measured)**: the same
  updates reading their batches from the device sources (SVAE and LC in rollouts).
* **FLOPs per update (counted)**: ``torch.utils.flop_counter.FlopCounterMode`` over one update's
  batches (the eager kernel's, as a GPU builds them), forward and backward (matrix products;
  the elementwise work is not counted), and the aten operations one update dispatches (views
  excluded: each would be a kernel launch on a GPU).
* **paper schedule on one H100 (estimated)**: per model, updates of the whole schedule on the
  full split's training windows x max(FLOPs / the assumed sustained FLOP/s, operations x the
  assumed launch cost): the GPU computes while the host launches, so the slower of the two
  sets the pace. Both assumptions are printed (``--sustained-tflops``, ``--launch-us``).

Usage (the dataset from ``hands-data synth data/session-full && hands-data convert
data/session-full --out data/ds-full``):

    .venv/bin/python benchmarks/bench_train.py --dataset data/ds-full --root data/splits-full \\
        [--repeat 5] [--rollouts 4] [--updates 6] [--threads 1] [--only smoke|paper]
"""

from __future__ import annotations

import argparse
import statistics
import time
from collections.abc import Callable
from dataclasses import dataclass

import torch
from torch.utils._python_dispatch import TorchDispatchMode
from torch.utils.flop_counter import FlopCounterMode

from hands_data.models import device_data
from hands_data.models.config import ModelsConfig, preset
from hands_data.models.data import SplitTrajectorySource, SplitWindowSource, split_layout
from hands_data.models.device_data import DeviceTrajectorySource, DeviceWindowSource
from hands_data.models.sources import Batch, TrajectorySource, WindowSource
from hands_data.models.training import (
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
)
from hands_data.split import Split, make_split, open_split

#: H100 SXM dense float32 peak (non-tensor-core; PyTorch's default float32 matmul precision
#: does not use TF32), FLOP/s.
H100_FP32_PEAK = 66.9e12


def _ms(xs: list[float]) -> str:
    return f"{min(xs) * 1e3:8.2f} / {statistics.median(xs) * 1e3:8.2f}"


def _interleaved(fns: dict[str, Callable[[], int]], repeat: int) -> dict[str, list[float]]:
    """Seconds per update of each ``fn`` (which returns the updates it made), the functions
    taking turns ``repeat`` times after one warm-up each."""
    for fn in fns.values():
        fn()
    out: dict[str, list[float]] = {k: [] for k in fns}
    for _ in range(repeat):
        for name, fn in fns.items():
            t0 = time.perf_counter()
            n = fn()
            out[name].append((time.perf_counter() - t0) / n)
    return out


def _times(fn: Callable[[], object], n: int) -> Callable[[], int]:
    """``fn`` called ``n`` times, returning ``n`` (an update count for :func:`_interleaved`)."""
    def run() -> int:
        for _ in range(n):
            fn()
        return n
    return run


def _old_rollout(src: SplitTrajectorySource, idx: torch.Tensor, steps: int, gen: torch.Generator) -> None:
    """The data work of one rollout as ``rollout_train`` did it before the device sources."""
    hist = src.seed_history(idx)
    for k in range(steps):
        b = src.batch(idx, k, hist)
        out = b["target"] + 0.01  # stands in for the model's output
        student = (torch.rand(1, generator=gen) < 0.5).expand(len(idx))
        pred = src.to_world(idx, k, out.detach().cpu())
        true = src.to_world(idx, k, b["target"])
        hist = torch.cat([hist[:, 1:], torch.where(student[:, None], pred, true)[:, None]], dim=1)


def _new_rollout(src: TrajectorySource, idx: torch.Tensor, steps: int, gen: torch.Generator) -> None:
    """The data work of one rollout as ``rollout_train`` does it now."""
    def step(b: Batch) -> tuple[torch.Tensor, object]:
        return b["target"] + 0.01, None

    rollout_train(src, idx, steps, 0.5, gen, step)  # type: ignore[arg-type]


@dataclass
class _Models:
    cfg: ModelsConfig
    svae: torch.nn.Module
    lc: torch.nn.Module
    rot: torch.nn.Module
    timing: torch.nn.Module


class _CountOps(TorchDispatchMode):
    """Counts the aten operations dispatched, views excluded."""

    def __init__(self) -> None:
        super().__init__()
        self.n = 0

    def __torch_dispatch__(self, func, types, args=(), kwargs=None):  # type: ignore[no-untyped-def]
        if not getattr(func, "is_view", False):
            self.n += 1
        return func(*args, **(kwargs or {}))


def _config(name: str, sp: Split) -> ModelsConfig:
    """The preset with the split's window and rollout."""
    cfg = preset(name)
    o = sp.manifest.options
    return cfg.model_copy(update={"common": cfg.common.model_copy(update={"T": o.window}),
                                  "svae": cfg.svae.model_copy(update={"l": o.rollout})})


def _bench_config(name: str, sp: Split, args: argparse.Namespace) -> dict[str, dict[str, float]]:
    cfg = _config(name, sp)
    lay = split_layout(sp)
    B, L = cfg.common.batch, cfg.svae.l
    gen = torch.Generator().manual_seed(0)
    old = SplitTrajectorySource(sp, "train")
    new = DeviceTrajectorySource(sp, "train", "cpu", steps=L)
    eager = DeviceTrajectorySource(sp, "train", "cpu", steps=L, fuse=False)
    new32 = DeviceTrajectorySource(sp, "train", "cpu", steps=L, compute=torch.float32)
    kernel = "fused" if new._human.fused is not None else f"eager ({device_data.fused_kernel()})"
    starts = epoch_batches(len(old), B, gen)[: args.rollouts]
    print(f"\n== {name}: B {B}, T {lay.T}, l {L}, J {lay.J}; train windows {dict(sp.manifest.train.windows)}; "
          f"{args.threads} thread(s); min / median of {args.repeat} interleaved timings")

    def rollouts(fn: Callable[..., None], src: object) -> Callable[[], int]:
        def run() -> int:
            g = torch.Generator().manual_seed(1)
            for idx in starts:
                fn(src, idx, L, g)
            return len(starts) * L
        return run

    data = _interleaved({"numpy": rollouts(_old_rollout, old), "device": rollouts(_new_rollout, new),
                         "device-eager": rollouts(_new_rollout, eager), "device-f32": rollouts(_new_rollout, new32)},
                        args.repeat)
    med = {k: statistics.median(v) for k, v in data.items()}
    print(f"data path, ms per update (measured)    min / median   (device: the default, {kernel} kernel)")
    for k, v in data.items():
        ratio = "" if k == "numpy" else f"   numpy / {k} = {med['numpy'] / med[k]:.1f}x"
        print(f"  trajectory {k:12s}        {_ms(v)}{ratio}")
    win: dict[str, dict[str, Callable[[], int]]] = {}
    for task in ("rot", "timing"):
        o, d = SplitWindowSource(sp, "train", task), DeviceWindowSource(sp, "train", task, "cpu")  # type: ignore[arg-type]
        idxs = epoch_batches(len(o), B, gen)[: args.updates]

        def batches(src: WindowSource, idxs: list[torch.Tensor] = idxs) -> Callable[[], int]:
            def run() -> int:
                for i in idxs:
                    src.batch(i)
                return len(idxs)
            return run

        win[task] = {"numpy": batches(o), "device": batches(d)}
        t = _interleaved(win[task], args.repeat)
        r = statistics.median(t["numpy"]) / statistics.median(t["device"])
        print(f"  {task:6s} numpy / device       {_ms(t['numpy'])} / {_ms(t['device'])}   ratio {r:.1f}x")
        data[f"{task}-numpy"], data[f"{task}-device"] = t["numpy"], t["device"]

    svae, lc = build_trajectory(lay, cfg, 0)
    m = _Models(cfg, svae, lc, build_rot(lay, cfg, 0), build_timing(lay, cfg, 0))
    res = _models(m, sp, new, eager, starts, args)
    res["data"] = {k: statistics.median(v) for k, v in data.items()}
    return res


def _models(m: _Models, sp: Split, traj: DeviceTrajectorySource, traj_eager: DeviceTrajectorySource,
            starts: list[torch.Tensor], args: argparse.Namespace) -> dict[str, dict[str, float]]:
    """Updates timed with the default sources (``traj``); FLOPs and operations counted with the
    eager kernel's (``traj_eager``), the one a GPU runs."""
    L, B = m.cfg.svae.l, m.cfg.common.batch
    gen = torch.Generator().manual_seed(2)
    rot_src = DeviceWindowSource(sp, "train", "rot", "cpu")
    tim_src = DeviceWindowSource(sp, "train", "timing", "cpu")
    rot_eager = DeviceWindowSource(sp, "train", "rot", "cpu", fuse=False)
    tim_eager = DeviceWindowSource(sp, "train", "timing", "cpu", fuse=False)
    opt_s, opt_r, opt_t = adam(m.svae, 1e-4), adam(m.rot, 1e-4), adam(m.timing, 1e-4)
    b_traj = traj.batch(starts[0], 0, None)
    b_rot = rot_src.batch(epoch_batches(len(rot_src), B, gen)[0])
    b_tim = tim_src.batch(epoch_batches(len(tim_src), B, gen)[0])
    n = args.updates
    svae_only = _times(lambda: svae_step(m.svae, opt_s, b_traj, 0.1, gen), n)
    rot_only = _times(lambda: rot_step(m.rot, opt_r, b_rot, 0.1, gen), n)
    tim_only = _times(lambda: timing_step(m.timing, opt_t, b_tim), n)
    rolls = max(1, n // L)

    def svae_full() -> int:
        for idx in starts[:rolls]:
            rollout_train(traj, idx, L, 0.5, gen, lambda b: svae_step(m.svae, opt_s, b, 0.1, gen))
        return rolls * L

    rot_idx = epoch_batches(len(rot_src), B, gen)[:n]
    tim_idx = epoch_batches(len(tim_src), B, gen)[:n]
    it_rot, it_tim = iter(rot_idx * (args.repeat + 1)), iter(tim_idx * (args.repeat + 1))
    rot_full = _times(lambda: rot_step(m.rot, opt_r, rot_src.batch(next(it_rot)), 0.1, gen), len(rot_idx))
    tim_full = _times(lambda: timing_step(m.timing, opt_t, tim_src.batch(next(it_tim))), len(tim_idx))
    t1 = _interleaved({"svae-only": svae_only, "svae-full": svae_full, "rot-only": rot_only, "rot-full": rot_full,
                       "timing-only": tim_only, "timing-full": tim_full}, args.repeat)
    counted: dict[str, tuple[float, int]] = {}

    def count(name: str, fn: Callable[[], object], updates: int = 1) -> None:
        with FlopCounterMode(display=False) as fc:
            fn()
        with _CountOps() as ops:
            fn()
        counted[name] = (float(fc.get_total_flops()) / updates, round(ops.n / updates))

    # updates as the epoch loop runs them: the batches, the model's forward, backward and Adam
    # step and, for the SVAE and the LC, a whole rollout's bookkeeping, divided by its l updates
    count("svae", lambda: rollout_train(traj_eager, starts[1], L, 0.5, gen,
                                        lambda b: svae_step(m.svae, opt_s, b, 0.1, gen)), L)
    count("rot", lambda: rot_step(m.rot, opt_r, rot_eager.batch(rot_idx[0]), 0.1, gen))
    count("timing", lambda: timing_step(m.timing, opt_t, tim_eager.batch(tim_idx[0])))
    freeze(m.svae)
    opt_l = adam(m.lc, 1e-4)
    lc_only = _times(lambda: lc_step(m.svae, m.lc, opt_l, b_traj, with_rec=True, generator=gen), n)

    def lc_full() -> int:
        for idx in starts[:rolls]:
            rollout_train(traj, idx, L, 1.0, gen,
                          lambda b: lc_step(m.svae, m.lc, opt_l, b, with_rec=True, generator=gen))  # type: ignore[arg-type, return-value]
        return rolls * L

    lc_kl = _times(lambda: lc_step(m.svae, m.lc, opt_l, b_traj, with_rec=False, generator=gen), n)
    t2 = _interleaved({"lc-only": lc_only, "lc-full": lc_full, "lc-kl-only": lc_kl}, args.repeat)
    times = {**t1, **t2}
    print("update, ms (measured)            model-only (min / median)   full (min / median)   full / model-only")
    for model in ("svae", "lc", "rot", "timing"):
        a, f = times[f"{model}-only"], times[f"{model}-full"]
        print(f"  {model:7s}                        {_ms(a)}        {_ms(f)}      "
              f"{statistics.median(f) / statistics.median(a):.3f}")
    print(f"  lc, KL only (model-only)       {_ms(times['lc-kl-only'])}")

    count("lc", lambda: rollout_train(traj_eager, starts[1], L, 1.0, gen,
                                      lambda b: lc_step(m.svae, m.lc, opt_l, b, with_rec=True,  # type: ignore[arg-type, return-value]
                                                        generator=gen)), L)
    count("lc-kl", lambda: lc_step(m.svae, m.lc, opt_l, traj_eager.batch(starts[1], 0, None), with_rec=False,
                                   generator=gen))
    print("per update (counted)     GFLOP (fwd + bwd)   aten ops")
    for k, (fl, ops_n) in counted.items():
        print(f"  {k:7s}                 {fl / 1e9:10.3f}        {ops_n:6d}")
    return {"time": {k: statistics.median(v) for k, v in times.items()},
            "flops": {k: v[0] for k, v in counted.items()}, "ops": {k: float(v[1]) for k, v in counted.items()}}


def _estimate(res: dict[str, dict[str, float]], sp: Split, cfg: ModelsConfig, args: argparse.Namespace) -> None:
    B, L = cfg.common.batch, cfg.svae.l
    W = sp.manifest.train.windows
    s1, s2 = cfg.svae.stage1, cfg.svae.stage2
    nb = W["trajectory"] // B
    schedule = {  # model: (updates of the whole schedule, FLOPs and ops per update)
        "svae": (s1.epochs * nb * L, "svae"),
        "lc (KL only)": (s2.kl_only * nb, "lc-kl"),
        "lc (KL + rec)": ((s2.epochs - s2.kl_only) * nb * L, "lc"),
        "rot": (cfg.rot.epochs * (W["rot"] // B), "rot"),
        "timing": (cfg.timing.epochs * (W["timing"] // B), "timing"),
    }
    flops_s = args.sustained_tflops * 1e12
    launch = args.launch_us * 1e-6
    print(f"\n== paper schedule on one H100, full synthetic split ({W['trajectory']:,} trajectory, {W['rot']:,} rot, "
          f"{W['timing']:,} timing training windows; B {B}, l {L}): ESTIMATED")
    print(f"  assumed: sustained {args.sustained_tflops:.1f} TFLOP/s (= {flops_s / H100_FP32_PEAK:.0%} of the H100 "
          f"SXM's {H100_FP32_PEAK / 1e12:.1f} TFLOP/s dense float32 peak), {args.launch_us:.0f} us of host time per "
          "launched operation; measured: FLOPs and operations per update (above)")
    total = 0.0
    for model, (updates, key) in schedule.items():
        compute = updates * res["flops"][key] / flops_s
        host = updates * res["ops"][key] * launch
        t = max(compute, host)
        total += t
        print(f"  {model:14s} {updates:>11,} updates: compute {compute / 3600:6.2f} h, launches {host / 3600:6.2f} h "
              f"-> {t / 3600:6.2f} h ({'launch' if host > compute else 'compute'}-bound)")
    print(f"  whole schedule: {total / 3600:.1f} h (goal: under 6 h)")
    cpu = (schedule["svae"][0] * res["time"]["svae-full"] + schedule["lc (KL only)"][0] * res["time"]["lc-kl-only"]
           + schedule["lc (KL + rec)"][0] * res["time"]["lc-full"] + schedule["rot"][0] * res["time"]["rot-full"]
           + schedule["timing"][0] * res["time"]["timing-full"])
    print(f"  the same schedule at this CPU's measured full-update medians: {cpu / 3600:,.0f} h")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--dataset", required=True)
    ap.add_argument("--root", required=True)
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--rollouts", type=int, default=4, help="batches of starts per data-path timing")
    ap.add_argument("--updates", type=int, default=6, help="updates per model timing")
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--only", choices=("smoke", "paper"))
    ap.add_argument("--sustained-tflops", type=float, default=0.2 * H100_FP32_PEAK / 1e12,
                    help="assumed sustained float32 TFLOP/s on the H100 (default: 20%% of its peak)")
    ap.add_argument("--launch-us", type=float, default=8.0, help="assumed host time per launched operation (us)")
    args = ap.parse_args()
    torch.set_num_threads(args.threads)
    print(f"torch {torch.__version__}, {torch.get_num_threads()} thread(s)")
    made = {"smoke": dict(window=5, rollout=3), "paper": dict(window=25, rollout=10)}
    names = {"smoke": "bench-t5", "paper": "full"}
    res = {}
    for name in (args.only,) if args.only else ("smoke", "paper"):
        path = make_split(args.dataset, names[name], root=args.root, materialize=True, **made[name]).path
        res[name] = _bench_config(name, open_split(path), args)
    if "paper" in res:
        sp = open_split(make_split(args.dataset, "full", root=args.root, materialize=True, window=25, rollout=10).path)
        _estimate(res["paper"], sp, _config("paper", sp), args)


if __name__ == "__main__":
    main()
