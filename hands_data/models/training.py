"""Training steps and resumable epoch loops for the SVAE + LC, the ROT CVAE and the timing model.

The loops read batches from the protocols in ``sources`` and know nothing of files. Every
random draw comes from the run's two generators, seeded once from the run seed: the data order
from a CPU ``torch.Generator`` (one permutation an epoch, sent to the source's
``index_device`` at once), the scheduled-sampling Bernoulli and the reparameterisation noise
from a generator on the training device (``draw_seed``), so a run is deterministic on a device.
Within an epoch nothing is copied between host and device and nothing waits for the device:
with the sources of ``device_data`` the batches, predictions and robot histories stay on it,
and the step losses stay device tensors until the epoch's log reads them, once (the numpy
sources of ``data`` still work, copying as they must). After each epoch the whole state
(weights, optimiser, generators, progress, log) is written to one safetensors checkpoint; a
resumed run continues from it and ends with the same weights as an uninterrupted run on the
same kind of device. A checkpoint resumes on another device too: the optimiser state follows
the parameters, and the draw generator, whose state does not carry over between device kinds,
restarts from ``draw_seed(seed, stage, epoch)``.

SVAE stage 1 (spec §2.6): per batch of start indices, ``l`` rollout steps with an optimiser step
at each; after a step, one Bernoulli(p) per batch (``sampling: per_sample``: per sample) picks
the detached prediction or the ground truth as the next robot history frame, mapped back to the
world by the source. Stage 2: the encoder and decoder are frozen (no gradients, unchanged), the
LC is trained on ``KL(q_enc || p_lc)`` alone (teacher-forced, one step per start) for ``kl_only``
epochs, then on ``KL + rec`` over rollouts with ``z ~ p_lc`` and feed-back probability
``sampling_p``.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
import torch.nn.functional as F
from torch import Tensor, nn

from hands_data.errors import CheckpointError, ModelConfigError, OutputExistsError
from hands_data.models.checkpoint import (
    check_checkpoint,
    checkpoint_keys,
    optimizer_from_tensors,
    optimizer_tensors,
    read_checkpoint,
    write_checkpoint,
)
from hands_data.models.config import ModelsConfig
from hands_data.models.layout import FeatureLayout, flat_window, pack_frames
from hands_data.models.rot import RotCVAE, rot_loss
from hands_data.models.schedules import beta_at, lr_at, sampling_p_at
from hands_data.models.sources import Batch, TrajectorySource, WindowSource
from hands_data.models.svae import (
    SVAE,
    LatentController,
    kl_normal_normal,
    kl_standard_normal,
    reparameterise,
)
from hands_data.models.timing import TimingClassifier, timing_loss

__all__ = [
    "EpochLog",
    "RunSpec",
    "StepLosses",
    "adam",
    "apply_threads",
    "build_rot",
    "build_timing",
    "build_trajectory",
    "check_model_size",
    "check_resumable",
    "draw_seed",
    "epoch_batches",
    "training_state",
    "freeze",
    "lc_step",
    "model_parameters",
    "rollout_train",
    "rot_step",
    "svae_step",
    "timing_step",
    "train_rot",
    "train_timing",
    "train_trajectory",
]


#: The modules each kind of checkpoint holds (``model/<name>/...``).
MODULES = {"trajectory": ("svae", "lc"), "rot": ("rot",), "timing": ("timing",)}

#: The most parameters one task's model may have (the SVAE and LC together): 16x the paper's
#: 16 M-parameter SVAE. Training holds 16 bytes per parameter (weights, gradients, Adam's two
#: moments, float32), so this is 4 GiB; every config width can be in bounds while their product
#: is not, hence this bound too.
MAX_PARAMETERS = 1 << 28

#: The config section whose sizes make each task's model (named when it is too large).
_SECTIONS = {"trajectory": "svae", "rot": "rot", "timing": "timing"}


def model_parameters(task: str, layout: FeatureLayout, config: ModelsConfig) -> int:
    """The parameter count of ``task``'s model for ``layout`` and ``config``, from a model built
    on the ``meta`` device: exact, and nothing is allocated."""
    with torch.device("meta"):
        if task == "trajectory":
            modules: tuple[nn.Module, ...] = (SVAE(layout, config.svae),
                                              LatentController(layout, config.svae.Z, config.svae.lc))
        elif task == "rot":
            modules = (RotCVAE(layout, config.rot),)
        else:
            modules = (TimingClassifier(layout, config.timing),)
    return sum(p.numel() for m in modules for p in m.parameters())


def check_model_size(task: str, layout: FeatureLayout, config: ModelsConfig, *,
                     config_path: str | Path | None = None) -> int:
    """Refuse (``ModelConfigError`` naming the config's section) a model of more than
    :data:`MAX_PARAMETERS` parameters, before it is allocated; returns the count."""
    n = model_parameters(task, layout, config)
    if n > MAX_PARAMETERS:
        raise ModelConfigError(
            config_path, _SECTIONS[task],
            f"the {task} model would have {n:,} parameters ({16 * n / 2**30:.1f} GiB to train), more than "
            f"{MAX_PARAMETERS:,}; make its layers narrower or fewer")
    return n


def training_state(path: Path, meta: dict[str, Any]) -> tuple[tuple[int, int, int], list[EpochLog]]:
    """``((stage, epoch, steps), log)`` of a training checkpoint's metadata; ``CheckpointError``
    when they are missing or of the wrong types."""
    try:
        prog = meta["progress"]
        progress = (int(prog["stage"]), int(prog["epoch"]), int(prog["steps"]))
        log = [EpochLog(**r) for r in meta.get("log", [])]
        int(meta["seed"])
        if not isinstance(meta.get("optim", {}), dict):
            raise TypeError("optim is not an object")
    except (KeyError, TypeError, ValueError) as e:
        raise CheckpointError(path, f"incomplete training state in the checkpoint ({type(e).__name__}: {e})") from None
    return progress, log


def check_resumable(path: Path, layout: FeatureLayout, *, kind: str, split_hash: str | None,
                    config: ModelsConfig, seed: int) -> dict[str, Any]:
    """Everything a resume from ``path`` needs, checked from its header (no tensor is read):
    kind, feature layout, split, config, seed, the training state's types, the whole file
    there, every module's weights and the generator states. Returns the metadata; raises
    ``CheckpointError`` / ``CheckpointLayoutError``."""
    meta = check_checkpoint(path, layout, kind=kind, split_hash=split_hash)
    if meta.get("config") != config.model_dump(mode="json"):
        raise CheckpointError(path, "checkpoint was written with another config; resume needs the same config")
    if meta.get("seed") != seed:
        raise CheckpointError(path, f"checkpoint was written with seed {meta.get('seed')}, not {seed}")
    training_state(path, meta)
    keys = checkpoint_keys(path)
    missing = [k for k in ("rng/run", "rng/torch") if k not in keys]
    missing += [f"model/{m}/" for m in MODULES[kind] if not any(k.startswith(f"model/{m}/") for k in keys)]
    if missing:
        raise CheckpointError(path, f"incomplete training state in the checkpoint (no {', '.join(missing)})")
    return meta


@dataclass
class StepLosses:
    """Losses of one optimiser step: detached 0-d tensors on the training device (read only
    once an epoch, :func:`epoch_means`), or floats."""

    loss: Tensor | float
    rec: Tensor | float | None = None
    kl: Tensor | float | None = None


def epoch_means(losses: Sequence[StepLosses]) -> tuple[float, float | None, float | None]:
    """Mean ``(loss, rec, kl)`` over steps (``None`` where no step has one, loss 0.0 without
    steps), in float64, read from the device with one ``tolist()``."""
    cols: list[Tensor] = []
    names = []
    for name in ("loss", "rec", "kl"):
        vals = [getattr(s, name) for s in losses if getattr(s, name) is not None]
        if vals:
            ts = [v.detach() if isinstance(v, Tensor) else torch.tensor(float(v)) for v in vals]
            cols.append(torch.stack(ts).to(torch.float64).mean())  # one kernel a column
            names.append(name)
    got = dict(zip(names, torch.stack(cols).tolist(), strict=True)) if cols else {}
    return got.get("loss", 0.0), got.get("rec"), got.get("kl")


@dataclass
class EpochLog:
    """One epoch of one model: schedule values and mean losses over its optimiser steps."""

    model: str
    stage: int
    epoch: int
    lr: float
    beta: float | None
    p: float | None
    loss: float
    rec: float | None
    kl: float | None
    steps: int
    seconds: float


@dataclass
class RunSpec:
    """What a training run records and where it checkpoints.

    ``checkpoint``: the file rewritten after every epoch (``None``: no checkpoints). ``resume``:
    continue from it (it must exist and fit config, layout and split). Without ``resume`` an
    existing file is only replaced with ``force``.
    """

    config: ModelsConfig
    layout: FeatureLayout
    seed: int = 0
    split_hash: str | None = None
    checkpoint: Path | None = None
    resume: bool = False
    force: bool = False
    device: str = "cpu"
    extra_tensors: dict[str, Tensor] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.checkpoint is not None:
            self.checkpoint = Path(self.checkpoint)


def apply_threads(config: ModelsConfig) -> None:
    """``torch.set_num_threads`` from ``common.threads`` (``auto`` leaves torch's choice)."""
    if config.common.threads != "auto":
        torch.set_num_threads(int(config.common.threads))


def build_trajectory(layout: FeatureLayout, config: ModelsConfig, seed: int) -> tuple[SVAE, LatentController]:
    """The SVAE and LC with weights initialised from ``seed``."""
    torch.manual_seed(seed)
    return SVAE(layout, config.svae), LatentController(layout, config.svae.Z, config.svae.lc)


def build_rot(layout: FeatureLayout, config: ModelsConfig, seed: int) -> RotCVAE:
    torch.manual_seed(seed)
    return RotCVAE(layout, config.rot)


def build_timing(layout: FeatureLayout, config: ModelsConfig, seed: int) -> TimingClassifier:
    torch.manual_seed(seed)
    return TimingClassifier(layout, config.timing)


def freeze(module: nn.Module) -> None:
    """No gradients (stale ones dropped) and eval mode for every parameter of ``module``."""
    for p in module.parameters():
        p.grad = None
    module.requires_grad_(False)
    module.eval()


def epoch_batches(n: int, batch: int, generator: torch.Generator,
                  device: torch.device | str | None = None) -> list[Tensor]:
    """A random permutation of ``0..n-1`` drawn from ``generator`` (a CPU generator), sent to
    ``device`` (default: where it was drawn) with one copy, cut into batches of ``batch``, the
    rest dropped."""
    perm = torch.randperm(n, generator=generator)
    if device is not None:
        perm = perm.to(device)
    return [perm[i : i + batch] for i in range(0, n - batch + 1, batch)]


def draw_seed(seed: int, stage: int = 0, epoch: int = 0) -> int:
    """The seed of a run's draw generator (scheduled sampling, reparameterisation noise): bit 32
    set above the 32-bit run ``seed`` (so the run's two generators never share a stream), and
    ``stage`` and ``epoch`` above it for a resume that cannot restore the generator's state (a
    checkpoint of another kind of device)."""
    return (seed | 1 << 32 | stage << 33 | epoch << 35) % (1 << 63)


def _index_device(source: object) -> torch.device | None:
    """Where a source wants its indices (the device sources say so; numpy sources: the CPU)."""
    dev = getattr(source, "index_device", None)
    return dev if isinstance(dev, torch.device) else None


def _to(batch: Batch, device: str) -> Batch:
    return {k: v.to(device) for k, v in batch.items()}


def _svae_inputs(b: Batch) -> tuple[Tensor, Tensor, Tensor]:
    """``(e, x, c)``: encoder window, target (future) window, decoder condition."""
    c = flat_window(b["past_human"], b["past_robot"])
    x = flat_window(b["future_human"], b["future_robot"])
    return torch.cat([c, x], dim=-1), x, c


def _optimise(opt: torch.optim.Optimizer, loss: Tensor) -> None:
    opt.zero_grad(set_to_none=True)
    loss.backward()
    opt.step()


def svae_step(
    svae: SVAE, opt: torch.optim.Optimizer | None, b: Batch, beta: float, generator: torch.Generator
) -> tuple[Tensor, StepLosses]:
    """One stage-1 step on a batch: ``L_rec + beta L_KL``; returns the detached output ``(B, 3)``."""
    e, x, c = _svae_inputs(b)
    out, mu, logvar = svae(e, x, c, generator)
    rec = F.mse_loss(out, b["target"])
    kl = kl_standard_normal(mu, logvar)
    loss = rec + beta * kl
    if opt is not None:
        _optimise(opt, loss)
    return out.detach(), StepLosses(loss.detach(), rec.detach(), kl.detach())


def lc_step(
    svae: SVAE, lc: LatentController, opt: torch.optim.Optimizer | None, b: Batch, *,
    with_rec: bool, generator: torch.Generator,
) -> tuple[Tensor | None, StepLosses]:
    """One stage-2 step: ``KL(q_enc || p_lc)`` (+ ``L_rec`` with ``z ~ p_lc`` through the frozen
    decoder); returns the detached output ``(B, 3)`` when decoding."""
    e, x, c = _svae_inputs(b)
    with torch.no_grad():
        mu_q, logvar_q = svae.encoder(e, x)
    mu_p, logvar_p = lc(pack_frames(b["past_human"], b["past_robot"]), b["state"])
    align = kl_normal_normal(mu_q, logvar_q, mu_p, logvar_p)
    out = None
    rec = None
    loss = align
    if with_rec:
        out = svae.decode(reparameterise(mu_p, logvar_p, generator), c)
        rec = F.mse_loss(out, b["target"])
        loss = align + rec
    if opt is not None:
        _optimise(opt, loss)
    return (None if out is None else out.detach()), StepLosses(
        loss.detach(), None if rec is None else rec.detach(), align.detach()
    )


def rollout_train(
    source: TrajectorySource,
    idx: Tensor,
    steps: int,
    p: float,
    generator: torch.Generator,
    step: Callable[[Batch], tuple[Tensor, StepLosses]],
    *,
    per_sample: bool = False,
    device: str = "cpu",
) -> tuple[list[StepLosses], Tensor]:
    """``steps`` rollout steps from the ground-truth seed history, ``step`` (which optimises)
    at each; returns the step losses and the final robot history ``(B, T, 3)``, world metres.

    After each step one ``torch.rand(1)`` (``per_sample``: ``torch.rand(B)``) is drawn from
    ``generator`` on its device; where it is below ``p`` the next history frame is the detached
    prediction, otherwise the ground truth ``r_t``, mapped to the world by the source. With a
    device source and ``generator`` on the training device nothing leaves the device.
    """
    hist = source.seed_history(idx)
    losses = []
    n = len(idx)
    for k in range(steps):
        b = source.batch(idx, k, hist)
        out, sl = step(_to(b, device))
        losses.append(sl)
        draw = torch.rand(n if per_sample else 1, generator=generator, device=generator.device)
        student = (draw < p).expand(n)
        out = out.detach()
        nxt = source.to_world(idx, k, torch.where(student[:, None].to(out.device), out, b["target"].to(out.device)))
        hist = torch.cat([hist[:, 1:], nxt[:, None, :].to(hist.device)], dim=1)
    return losses, hist


def rot_step(
    model: RotCVAE, opt: torch.optim.Optimizer | None, b: Batch, beta: float, generator: torch.Generator
) -> StepLosses:
    """One ROT step: ``0.5 (|p_hat - p|^2 + |q_hat - q|^2) + beta KL``."""
    y_hat, mu, logvar = model(flat_window(b["human"], b["robot"]), b["target"], generator)
    loss, rec, kl = rot_loss(y_hat, b["target"], mu, logvar, beta)
    if opt is not None:
        _optimise(opt, loss)
    return StepLosses(loss.detach(), rec.detach(), kl.detach())


def timing_step(model: TimingClassifier, opt: torch.optim.Optimizer | None, b: Batch) -> StepLosses:
    """One timing step: BCE on logits."""
    loss = timing_loss(model(flat_window(b["human"])), b["label"], model.config.pos_weight)
    if opt is not None:
        _optimise(opt, loss)
    return StepLosses(loss.detach())


def _set_lr(opt: torch.optim.Optimizer, lr: float) -> None:
    for g in opt.param_groups:
        g["lr"] = lr


class _Run:
    """State shared by the three loops: generator, progress, log, checkpoints, resume."""

    def __init__(self, kind: str, spec: RunSpec, modules: dict[str, nn.Module], n_samples: int) -> None:
        self.kind = kind
        self.spec = spec
        self.modules = modules
        self.generator = torch.Generator().manual_seed(spec.seed)  # data order, on the CPU
        self.device = torch.device(spec.device)
        self.draws = torch.Generator(device=self.device).manual_seed(draw_seed(spec.seed))
        self.stage, self.epoch, self.steps = 1, 0, 0
        self.log: list[EpochLog] = []
        batch = spec.config.common.batch
        if n_samples < batch:
            raise ModelConfigError(
                None, "common.batch", f"batch {batch} is larger than the {n_samples} training samples"
            )
        for m in modules.values():
            m.to(spec.device)
        ck = spec.checkpoint
        if ck is not None and not spec.resume and ck.exists() and not spec.force:
            raise OutputExistsError(f"{ck}: a checkpoint exists; resume from it or replace it", path=ck)
        if spec.resume and (ck is None or not ck.exists()):
            raise CheckpointError(ck, "no checkpoint to resume from")

    def meta(self, optim: dict[str, Any]) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "config": self.spec.config.model_dump(mode="json"),
            "layout": self.spec.layout.to_dict(),
            "split_hash": self.spec.split_hash,
            "seed": self.spec.seed,
            "progress": {"stage": self.stage, "epoch": self.epoch, "steps": self.steps},
            "optim": optim,
            "draw_device": self.device.type,
            "log": [asdict(r) for r in self.log],
        }

    def save(self, optimizers: dict[str, torch.optim.Optimizer]) -> None:
        if self.spec.checkpoint is None:
            return
        tensors = {f"extra/{k}": v for k, v in self.spec.extra_tensors.items()}
        groups = {}
        for name, opt in optimizers.items():
            t, g = optimizer_tensors(name, opt)
            tensors.update(t)
            groups[name] = g
        tensors["rng/run"] = self.generator.get_state()
        tensors["rng/draw"] = self.draws.get_state()  # a CPU ByteTensor for every kind of device
        tensors["rng/torch"] = torch.get_rng_state()
        write_checkpoint(self.spec.checkpoint, self.modules, self.meta(groups), tensors=tensors)

    def restore(
        self, optimizers: Callable[[int], dict[str, torch.optim.Optimizer]]
    ) -> dict[str, torch.optim.Optimizer]:
        """Load the checkpoint; ``optimizers(stage)`` builds the optimisers to fill."""
        path = self.spec.checkpoint
        assert path is not None
        check_resumable(path, self.spec.layout, kind=self.kind, split_hash=self.spec.split_hash,
                        config=self.spec.config, seed=self.spec.seed)
        ckpt = read_checkpoint(path)
        (self.stage, self.epoch, self.steps), log = training_state(path, ckpt.meta)
        for name, module in self.modules.items():
            try:
                module.load_state_dict(ckpt.module_state(name), strict=True)
            except RuntimeError as e:
                raise CheckpointError(path, f"weights of {name!r} do not fit the model ({e})") from None
        try:
            opts = optimizers(self.stage)
            for name, opt in opts.items():
                optimizer_from_tensors(ckpt, name, opt)
            self.generator.set_state(ckpt.tensors["rng/run"])
            if "rng/draw" in ckpt.tensors and ckpt.meta.get("draw_device") == self.device.type:
                self.draws.set_state(ckpt.tensors["rng/draw"])
            else:  # written on another kind of device (or before there was a draw generator)
                self.draws.manual_seed(draw_seed(self.spec.seed, self.stage, self.epoch))
            torch.set_rng_state(ckpt.tensors["rng/torch"])
        except CheckpointError:
            raise
        except (KeyError, TypeError, ValueError, RuntimeError) as e:
            raise CheckpointError(path, f"incomplete training state in the checkpoint "
                                        f"({type(e).__name__}: {e})") from None
        self.log = log
        return opts

    def finish_epoch(
        self, model: str, lr: float, beta: float | None, p: float | None, losses: list[StepLosses],
        t0: float, optimizers: dict[str, torch.optim.Optimizer], on_epoch: Callable[[EpochLog], None] | None,
    ) -> None:
        self.steps += len(losses)
        loss, rec_loss, kl = epoch_means(losses)  # the epoch's one read from the device
        rec = EpochLog(
            model=model, stage=self.stage, epoch=self.epoch, lr=lr, beta=beta, p=p, loss=loss, rec=rec_loss,
            kl=kl, steps=len(losses), seconds=time.perf_counter() - t0,
        )
        self.log.append(rec)
        self.save(optimizers)
        if on_epoch is not None:
            on_epoch(rec)


# Fused Adam (one kernel over all parameters) is 4-5x faster than the default on the CPU for the
# 16 M-parameter SVAE (35 vs 170 ms per step, 1 thread); CPU support arrived in torch 2.4.
_FUSED = tuple(int(v) for v in torch.__version__.split("+")[0].split(".")[:2]) >= (2, 4)


def adam(module: nn.Module, lr: float) -> torch.optim.Optimizer:
    """Adam (default betas, no weight decay) over the trainable parameters of ``module``."""
    return torch.optim.Adam([p for p in module.parameters() if p.requires_grad], lr=lr, fused=_FUSED or None)


def train_trajectory(
    svae: SVAE, lc: LatentController, source: TrajectorySource, spec: RunSpec,
    on_epoch: Callable[[EpochLog], None] | None = None,
) -> list[EpochLog]:
    """Stage 1 (SVAE) then stage 2 (LC, SVAE frozen); returns the log of every epoch."""
    cfg = spec.config.svae
    s1, s2 = cfg.stage1, cfg.stage2
    B = spec.config.common.batch
    run = _Run("trajectory", spec, {"svae": svae, "lc": lc}, len(source))

    def make(stage: int) -> dict[str, torch.optim.Optimizer]:
        if stage == 1:
            return {"stage1": adam(svae, s1.lr[0])}
        freeze(svae)
        return {"stage2": adam(lc, s2.lr[0])}

    opts = run.restore(make) if spec.resume else make(1)
    if run.stage == 1 and run.epoch == s1.epochs:
        run.stage, run.epoch = 2, 0
        opts = make(2)

    if run.stage == 1:
        svae.train()
        opt = opts["stage1"]
        while run.epoch < s1.epochs:
            run.epoch += 1
            t0 = time.perf_counter()
            lr = lr_at(run.epoch, s1.epochs, s1.lr, s1.lr_decay_start)
            beta = beta_at(run.epoch, s1.recon_only, s1.beta)
            p = sampling_p_at(run.epoch, s1.ramp)
            _set_lr(opt, lr)
            losses: list[StepLosses] = []
            for idx in epoch_batches(len(source), B, run.generator, _index_device(source)):
                step_losses, _ = rollout_train(
                    source, idx, cfg.l, p, run.draws,
                    lambda b: svae_step(svae, opt, b, beta, run.draws),  # noqa: B023
                    per_sample=cfg.sampling == "per_sample", device=spec.device,
                )
                losses += step_losses
            run.finish_epoch("svae", lr, beta, p, losses, t0, opts, on_epoch)
        run.stage, run.epoch = 2, 0
        opts = make(2)

    opt = opts["stage2"]
    lc.train()

    def decode_step(b: Batch) -> tuple[Tensor, StepLosses]:
        out, sl = lc_step(svae, lc, opt, b, with_rec=True, generator=run.draws)
        assert out is not None
        return out, sl

    while run.epoch < s2.epochs:
        run.epoch += 1
        t0 = time.perf_counter()
        lr = lr_at(run.epoch, s2.epochs, s2.lr, s2.lr_decay_start)
        _set_lr(opt, lr)
        kl_only = run.epoch <= s2.kl_only
        losses = []
        for idx in epoch_batches(len(source), B, run.generator, _index_device(source)):
            if kl_only:
                b = _to(source.batch(idx, 0, None), spec.device)
                losses.append(lc_step(svae, lc, opt, b, with_rec=False, generator=run.draws)[1])
            else:
                step_losses, _ = rollout_train(
                    source, idx, cfg.l, s2.sampling_p, run.draws, decode_step,
                    per_sample=cfg.sampling == "per_sample", device=spec.device,
                )
                losses += step_losses
        run.finish_epoch("lc", lr, None, None if kl_only else s2.sampling_p, losses, t0, opts, on_epoch)
    return run.log


def _train_windows(
    kind: str, model: nn.Module, source: WindowSource, spec: RunSpec, epochs: int, lr: float,
    step: Callable[[Batch, torch.optim.Optimizer, torch.Generator], StepLosses], beta: float | None,
    on_epoch: Callable[[EpochLog], None] | None,
) -> list[EpochLog]:
    run = _Run(kind, spec, {kind: model}, len(source))

    def make(stage: int) -> dict[str, torch.optim.Optimizer]:
        return {kind: adam(model, lr)}

    opts = run.restore(make) if spec.resume else make(1)
    model.train()
    while run.epoch < epochs:
        run.epoch += 1
        t0 = time.perf_counter()
        losses = [
            step(_to(source.batch(idx), spec.device), opts[kind], run.draws)
            for idx in epoch_batches(len(source), spec.config.common.batch, run.generator, _index_device(source))
        ]
        run.finish_epoch(kind, lr, beta, None, losses, t0, opts, on_epoch)
    return run.log


def train_rot(
    model: RotCVAE, source: WindowSource, spec: RunSpec, on_epoch: Callable[[EpochLog], None] | None = None
) -> list[EpochLog]:
    """The ROT CVAE at constant learning rate ``rot.lr`` for ``rot.epochs``."""
    cfg = spec.config.rot
    return _train_windows(
        "rot", model, source, spec, cfg.epochs, cfg.lr,
        lambda b, opt, g: rot_step(model, opt, b, cfg.beta, g), cfg.beta, on_epoch,
    )


def train_timing(
    model: TimingClassifier, source: WindowSource, spec: RunSpec, on_epoch: Callable[[EpochLog], None] | None = None
) -> list[EpochLog]:
    """The timing classifier at constant learning rate ``timing.lr`` for ``timing.epochs``."""
    cfg = spec.config.timing
    return _train_windows(
        "timing", model, source, spec, cfg.epochs, cfg.lr,
        lambda b, opt, g: timing_step(model, opt, b), None, on_epoch,
    )

