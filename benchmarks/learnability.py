"""Experiment: on a synthetic split where the signal is learnable, do the reference models beat
their trivial baselines?

The three checks of the issue, on the test side of a participant-level split:

* the timing classifier's per-event accuracy beats the majority class (and its frame accuracy);
* the SVAE's non-autoregressive MAE (LC mean latent) beats copy-last-position;
* the ROT model's position MAE beats predicting the training mean.

It generates a synthetic session (``hands_data.synth``: ``--pairings`` x ``--activities``
takes), converts it and splits it by couple (or reuses them), trains with a reduced configuration
(the paper's architectures and schedule shapes with smaller widths, a shorter window
``--window`` and fewer epochs, so that a shared 2-core CPU does it in well under an hour;
``--stride`` thins the *training* windows; the evaluation uses every frame of every test event)
written to ``RUN/config.json``, evaluates with ``hands-data evaluate``'s code and prints the
comparisons. No setting was chosen by looking at the test side: each variant below is reported
whatever it gives.

Variants (``--variants``): ``absolute`` (the paper's reading: the decoder predicts the absolute
next EE position) and ``delta`` (``svae.predict_delta``: a residual on the last EE position).

    .venv/bin/python benchmarks/learnability.py --work /tmp/learn [--pairings 6 --activities 6
        --window 10 --stride 3 --variants absolute delta --threads 1]
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path

import torch

from hands_data.models.evaluate import evaluate_run
from hands_data.models.run import train_reference
from hands_data.pipeline.conversion import convert
from hands_data.split import make_split
from hands_data.synth import generate_session

BASE = {
    "preset": "paper",
    "common": {"batch": 64, "threads": 1},
    "svae": {
        "Z": 8, "hidden": 64, "experts": 3, "gate_hidden": 32, "l": 3,
        "stage1": {"epochs": 10, "recon_only": 2, "ramp": [1, 5], "lr": [3e-4, 1e-6], "lr_decay_start": 5},
        "stage2": {"epochs": 5, "kl_only": 2, "lr": [3e-4, 1e-6], "lr_decay_start": 3},
        "lc": {"d_model": 64, "heads": 4, "mlp": [128, 128]},
    },
    "rot": {"epochs": 40, "lr": 3e-4},
    "timing": {"epochs": 20},
}


def _summary(m) -> dict:  # hands_data.store.run_folder.Metrics
    out = {}
    if m.trajectory is not None:
        t = m.trajectory
        out["trajectory"] = {
            "events": t.n_events, "frames": t.n_frames,
            "non_ar_cm": {k: v.mae_cm.overall_micro for k, v in t.non_ar.items()},
            "ar_cm": {k: v.mae_cm.overall_micro for k, v in t.ar.items()},
        }
    if m.rot is not None:
        r = m.rot
        out["rot"] = {"windows": r.n_windows, "mae_cm": r.model.mae_cm.overall_micro,
                      "train_mean_mae_cm": r.train_mean.mae_cm.overall_micro,
                      "angle_rad": r.model.angle_rad.overall_micro,
                      "train_mean_angle_rad": r.train_mean.angle_rad.overall_micro}
    if m.timing is not None:
        a, b = m.timing.model.overall_micro, m.timing.majority.overall_micro
        out["timing"] = {"event_acc": a.event_acc_kn, "majority_event_acc": b.event_acc_kn,
                         "frame_acc": a.frame_acc, "majority_frame_acc": b.frame_acc,
                         "balanced_acc": a.balanced_acc, "f1": a.f1}
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawDescriptionHelpFormatter)
    ap.add_argument("--work", type=Path, required=True, help="folder for the session, dataset, split and runs")
    ap.add_argument("--dataset", type=Path, default=None,
                    help="an existing converted synthetic dataset (default: generate one into WORK)")
    ap.add_argument("--task", default="all", help="what the first variant trains (later ones: trajectory)")
    ap.add_argument("--pairings", type=int, default=6)
    ap.add_argument("--activities", type=int, default=6)
    ap.add_argument("--window", type=int, default=10)
    ap.add_argument("--stride", type=int, default=3)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--variants", nargs="+", default=["absolute", "delta"])
    args = ap.parse_args()

    t0 = time.perf_counter()
    session, ds = args.work / "session", args.dataset or args.work / "ds"
    if args.dataset is None and not (session / "session.json").is_file():
        generate_session(session, pairings=args.pairings, activities=args.activities, seed=args.seed, audio_rate=8000)
    if args.dataset is None and not (ds / "dataset.json").is_file():
        report = convert(session, ds)
        assert report.ok, report.failed
    made = make_split(ds, f"learn-t{args.window}-s{args.stride}", root=args.work, window=args.window,
                      rollout=BASE["svae"]["l"], stride=args.stride, materialize=True, seed=args.seed,
                      test_couples=1 if args.dataset is None else 2)
    print(f"split {made.path} ({'reused' if made.reused else 'made'} in {time.perf_counter() - t0:.1f} s): "
          f"train {made.manifests[0].train.windows}, test {made.manifests[0].test.windows}, "
          f"test participants {made.manifests[0].test.participants}", flush=True)
    args.out = args.work / f"runs-t{args.window}-s{args.stride}"
    args.out.mkdir(parents=True, exist_ok=True)
    results = {}
    for i, variant in enumerate(args.variants):
        cfg = json.loads(json.dumps(BASE))
        cfg["common"]["threads"] = args.threads
        cfg["common"]["T"] = args.window
        cfg["svae"]["predict_delta"] = variant == "delta"
        cfg_path = args.out / f"config-{variant}.json"
        cfg_path.write_text(json.dumps(cfg, indent=2))
        run = args.out / variant
        task = args.task if i == 0 else "trajectory"  # rot and timing do not depend on the variant
        t1 = time.perf_counter()

        def on_epoch(t, rec, done, total, variant=variant):
            print(f"  {variant} {t} {rec.model} epoch {rec.epoch} ({done}/{total}) loss {rec.loss:.4g} "
                  f"{rec.seconds:.1f} s", flush=True)

        train_reference(task, made.path, cfg_path, run, seed=args.seed, resume=True, on_epoch=on_epoch)
        t_train = time.perf_counter() - t1
        m = evaluate_run(run)
        results[variant] = {"train_s": t_train, "eval_s": time.perf_counter() - t1 - t_train, **_summary(m)}
        print(json.dumps(results[variant], indent=2), flush=True)
    (args.out / "learnability.json").write_text(json.dumps(results, indent=2))
    print(f"torch {torch.__version__}, {args.threads} thread(s), total {time.perf_counter() - t0:.0f} s")
    first = results[args.variants[0]]
    if "rot" not in first:
        for variant, r in results.items():
            print(variant, json.dumps(r["trajectory"]))
        return
    for variant, r in results.items():
        t = r["trajectory"]
        print(f"{variant}: SVAE non-AR {t['non_ar_cm']['lc_mean']:.2f} cm vs copy-last "
              f"{t['non_ar_cm']['copy_last']:.2f} cm (const-vel {t['non_ar_cm']['const_vel']:.2f}); "
              f"AR {t['ar_cm']['lc_mean']:.2f} cm vs hold "
              f"{t['ar_cm']['hold']:.2f}, Kalman {t['ar_cm'].get('kalman', float('nan')):.2f}")
    r, tm = first["rot"], first["timing"]
    print(f"ROT MAE {r['mae_cm']:.2f} cm vs train mean {r['train_mean_mae_cm']:.2f} cm; angle {r['angle_rad']:.3f} "
          f"vs {r['train_mean_angle_rad']:.3f} rad")
    print(f"timing event acc {tm['event_acc']} vs majority {tm['majority_event_acc']}; frame acc "
          f"{tm['frame_acc']:.3f} vs {tm['majority_frame_acc']:.3f}")


if __name__ == "__main__":
    main()
