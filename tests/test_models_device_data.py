"""Batches built on the training device (``models.device_data``): equal to the numpy sources'
and to the naive oracle, in both precisions, resident or gathered on the host; the epoch loops
copy nothing between host and device; determinism and resume with them; the device checks."""

from __future__ import annotations

from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

import numpy as np  # noqa: E402
from typer.testing import CliRunner  # noqa: E402

from hands_data.errors import RunError  # noqa: E402
from hands_data.models import device_data  # noqa: E402
from hands_data.models.checkpoint import (  # noqa: E402
    optimizer_from_tensors,
    optimizer_tensors,
    read_checkpoint,
    write_checkpoint,
)
from hands_data.models.config import ModelsConfig, Stage1Config, Stage2Config, preset  # noqa: E402
from hands_data.models.data import SplitTrajectorySource, SplitWindowSource, split_layout  # noqa: E402
from hands_data.models.device_data import (  # noqa: E402
    DeviceTrajectorySource,
    DeviceWindowSource,
    fits_device,
    frame_bytes,
    split_device_bytes,
)
from hands_data.models.run import check_device  # noqa: E402
from hands_data.models.sources import TrajectorySource, WindowSource  # noqa: E402
from hands_data.models.training import (  # noqa: E402
    EpochLog,
    RunSpec,
    StepLosses,
    build_rot,
    build_timing,
    build_trajectory,
    epoch_batches,
    rollout_train,
    train_rot,
    train_timing,
    train_trajectory,
)
from hands_data.split import make_split, open_split  # noqa: E402
from hands_data.store.dataset import open_dataset  # noqa: E402

from .conftest import SMALL_SESSION  # noqa: E402
from .test_split import _naive_window  # noqa: E402
from .train_data import ROLLOUT, WINDOW  # noqa: E402

torch.set_num_threads(1)
T = WINDOW
ATOL = 1e-6  # on z-scored features (and metres, for the map back to the world)
#: float32 arithmetic on the human windows, the faster option: not exact where the rotation
#: mixes a small-std component with a large-std one (measured 4.3e-6 here: the pelvis' columns)
ATOL_FLOAT32_HUMAN = 1e-5
HUMAN_KEYS = ("past_human", "future_human", "human")
#: the human windows' kernels: the default (float64, fused on the CPU), float64 eager, float32
KERNELS = [pytest.param({}, id="default-fused"), pytest.param({"fuse": False}, id="float64-eager"),
           pytest.param({"compute": torch.float32}, id="float32")]


@pytest.fixture(scope="module")
def ds(synthetic, tmp_path_factory) -> Path:
    """A copy of ``SMALL_SESSION`` converted: the split is made inside it."""
    return synthetic.dataset_copy(tmp_path_factory.mktemp("device-src") / "ds", SMALL_SESSION)


@pytest.fixture(scope="module")
def sp(ds):
    made = make_split(ds, "dev", window=T, rollout=ROLLOUT, test_couples=1, materialize=True, seed=2)
    return open_split(made.path)


def _cfg(**epochs: int) -> ModelsConfig:
    """The smoke models at batch 16, rollout ``ROLLOUT`` and their own short schedules
    (``epochs`` of each section: stage1, stage2, rot, timing)."""
    s = preset("smoke")
    e1, e2 = epochs.get("stage1", 2), epochs.get("stage2", 2)
    svae = s.svae.model_copy(update={
        "l": ROLLOUT, "sampling": "per_batch",
        "stage1": Stage1Config(epochs=e1, recon_only=1, beta=0.1, ramp=(1, e1), lr=(1e-3, 1e-5), lr_decay_start=1),
        "stage2": Stage2Config(epochs=e2, kl_only=1, sampling_p=0.5, lr=(1e-3, 1e-5), lr_decay_start=1),
    })
    return s.model_copy(update={
        "common": s.common.model_copy(update={"batch": 16, "T": T}), "svae": svae,
        "rot": s.rot.model_copy(update={"epochs": epochs.get("rot", 2)}),
        "timing": s.timing.model_copy(update={"epochs": epochs.get("timing", 2)}),
    })


def _idx(n: int, k: int = 12, seed: int = 0) -> torch.Tensor:
    return torch.randperm(n, generator=torch.Generator().manual_seed(seed))[:k]


def _assert_batches_equal(got: dict, want: dict, kernel: dict | None = None) -> None:
    assert set(got) == set(want)
    for key, w in want.items():
        g = got[key]
        assert g.dtype == w.dtype and tuple(g.shape) == tuple(w.shape), key
        atol = ATOL_FLOAT32_HUMAN if (kernel or {}).get("compute") == torch.float32 and key in HUMAN_KEYS else ATOL
        np.testing.assert_allclose(g.numpy(), w.numpy(), rtol=0, atol=atol, err_msg=key)


# --- the same batches as today's numpy sources -----------------------------------------------
@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("resident", [True, False], ids=["resident", "host-gathered"])
def test_trajectory_batches_equal_the_numpy_source(sp, kernel, resident) -> None:
    ref = SplitTrajectorySource(sp, "train")
    dev = DeviceTrajectorySource(sp, "train", "cpu", resident=resident, **kernel)
    assert isinstance(dev, TrajectorySource) and len(dev) == len(ref) and dev.layout == ref.layout
    assert dev.resident is resident and dev.index_device == torch.device("cpu")
    rows = np.asarray(sp.task_rows("trajectory", "train"))
    robot = np.asarray(sp.arrays("train").robot, dtype=np.float64)
    for seed in range(2):
        idx = _idx(len(ref), seed=seed)
        hist = dev.seed_history(idx)  # a rollout: its frames gathered once, the steps cut from them
        torch.testing.assert_close(hist, ref.seed_history(idx), rtol=0, atol=0)
        for k in range(ROLLOUT):
            _assert_batches_equal(dev.batch(idx, k, hist), ref.batch(idx, k, hist), kernel)
            _assert_batches_equal(dev.batch(idx, k, None), ref.batch(idx, k, None), kernel)
            fresh = idx.clone()  # not the rollout's tensor: a batch of its own
            _assert_batches_equal(dev.batch(fresh, k, None), ref.batch(fresh, k, None), kernel)
            out = torch.randn(len(idx), 3, generator=torch.Generator().manual_seed(k))
            np.testing.assert_allclose(dev.to_world(idx, k, out).numpy(), ref.to_world(idx, k, out).numpy(),
                                       rtol=0, atol=ATOL)
            np.testing.assert_allclose(dev.to_world(fresh, k, out).numpy(), ref.to_world(fresh, k, out).numpy(),
                                       rtol=0, atol=ATOL)
            # round trip: the z-scored canonical target back in the world is the next EE position
            target = dev.batch(idx, k, hist)["target"]
            r = rows[idx.numpy()] + k + 1
            np.testing.assert_allclose(dev.to_world(idx, k, target).numpy(), robot[r], atol=1e-5)
            hist = torch.cat([hist[:, 1:], dev.to_world(idx, k, target)[:, None]], dim=1)


def test_a_changed_index_tensor_is_not_served_from_the_rollout(sp) -> None:
    ref = SplitTrajectorySource(sp, "train")
    dev = DeviceTrajectorySource(sp, "train", "cpu")
    idx = _idx(len(ref))
    dev.seed_history(idx)
    idx[0] = (idx[0] + 7) % len(ref)  # in place: the rollout's frames no longer fit
    _assert_batches_equal(dev.batch(idx, 1, None), ref.batch(idx, 1, None))
    with pytest.raises(ValueError, match="rollout step 3 outside"):
        dev.batch(idx, ROLLOUT, None)
    with pytest.raises(IndexError):
        dev.batch(torch.tensor([len(ref)]), 0, None)


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("resident", [True, False], ids=["resident", "host-gathered"])
@pytest.mark.parametrize("task", ["rot", "timing"])
def test_window_batches_equal_the_numpy_source(sp, task, kernel, resident) -> None:
    ref = SplitWindowSource(sp, "train", task)
    dev = DeviceWindowSource(sp, "train", task, "cpu", resident=resident, **kernel)
    assert isinstance(dev, WindowSource) and len(dev) == len(ref)
    for seed in range(3):
        idx = _idx(len(ref), 16, seed)
        _assert_batches_equal(dev.batch(idx), ref.batch(idx), kernel)


# --- the fused kernel --------------------------------------------------------------------------
def _human_windows(src: DeviceTrajectorySource, idx: torch.Tensor) -> list[torch.Tensor]:
    """A rollout's human windows (past and future, every step) and a batch of its own."""
    src.seed_history(idx)
    out = [src.batch(idx, k, None)[key] for k in range(ROLLOUT) for key in ("past_human", "future_human")]
    return out + [src.batch(idx.clone(), 1, None)["past_human"]]


def test_the_default_cpu_kernel_is_the_fused_one_and_builds_the_eager_ones_windows(sp) -> None:
    fused, eager = DeviceTrajectorySource(sp, "train", "cpu"), DeviceTrajectorySource(sp, "train", "cpu", fuse=False)
    assert fused._human.fused is not None, f"torch.compile could not build the kernel: {device_data.fused_kernel()}"
    assert eager._human.fused is None
    assert DeviceTrajectorySource(sp, "train", "cpu", compute=torch.float32)._human.fused is None
    for seed, k in ((0, 12), (1, 1), (2, 5)):  # batch sizes as the last batch of an epoch may have
        idx = _idx(len(fused), k, seed)
        for got, want in zip(_human_windows(fused, idx), _human_windows(eager, idx), strict=True):
            assert got.dtype == want.dtype == torch.float32 and got.shape == want.shape
            torch.testing.assert_close(got, want, rtol=0, atol=ATOL)
    for task in ("rot", "timing"):
        idx = _idx(len(sp.windows("train", task)), 9, 3)
        f, e = DeviceWindowSource(sp, "train", task, "cpu"), DeviceWindowSource(sp, "train", task, "cpu", fuse=False)
        assert f._human.fused is not None
        torch.testing.assert_close(f.batch(idx)["human"], e.batch(idx)["human"], rtol=0, atol=ATOL)


def test_under_a_dispatch_mode_the_fused_kernel_runs_eagerly_with_the_same_windows(sp) -> None:
    from torch.utils.flop_counter import FlopCounterMode

    src = DeviceTrajectorySource(sp, "train", "cpu")
    idx = _idx(len(src), 8, 4)
    want = _human_windows(src, idx)
    with FlopCounterMode(display=False):  # compiled code cannot run under one
        got = _human_windows(src, idx)
    for g, w in zip(got, want, strict=True):
        torch.testing.assert_close(g, w, rtol=0, atol=ATOL)


def test_a_kernel_that_does_not_compile_warns_once_and_leaves_the_eager_one(sp, monkeypatch) -> None:
    from hands_data.errors import HandsDataWarning

    def no_compiler(*args, **kwargs):  # noqa: ANN202 - stands in for torch.compile
        raise RuntimeError("InductorError: CppCompileError: no C++ compiler found\nmore lines")

    monkeypatch.setattr(device_data, "_FUSED", {})
    monkeypatch.setattr(torch, "compile", no_compiler)
    with pytest.warns(HandsDataWarning, match=r"eager kernel.*same batches.*no C\+\+ compiler found"):
        src = DeviceTrajectorySource(sp, "train", "cpu")
    assert src._human.fused is None
    import warnings

    with warnings.catch_warnings():
        warnings.simplefilter("error")  # once per process
        DeviceWindowSource(sp, "train", "rot", "cpu")
    ref = SplitTrajectorySource(sp, "train")
    idx = _idx(len(ref))
    _assert_batches_equal(src.batch(idx, 0, None), ref.batch(idx, 0, None))
    with pytest.raises(RunError, match=r"fuse=True: torch.compile could not build the fused kernel \(RuntimeError: "
                                       r"InductorError: CppCompileError: no C\+\+ compiler found\)"):
        DeviceTrajectorySource(sp, "train", "cpu", fuse=True)
    def no_upload(*args, **kwargs):  # noqa: ANN202 - a fuse= refused is refused before the upload
        raise AssertionError("the arrays were uploaded before fuse= was checked")

    monkeypatch.setattr(device_data, "_side_store", no_upload)
    with pytest.raises(RunError, match="the fused kernel computes float64 on the CPU, not torch.float32"):
        DeviceWindowSource(sp, "train", "timing", "cpu", compute=torch.float32, fuse=True)
    with pytest.raises(RunError, match="fuse=True: torch.compile could not build"):
        DeviceTrajectorySource(sp, "train", "cpu", fuse=True)


def test_with_torch_compile_disabled_the_eager_kernel_runs_and_says_why(sp, monkeypatch) -> None:
    """``torch.compile`` of a disabled dynamo returns the function itself: taking that for the
    fused kernel would run the slow eager expression instead of the eager kernel."""
    import torch._dynamo

    from hands_data.errors import HandsDataWarning

    monkeypatch.setattr(device_data, "_FUSED", {})
    why = r"torch.compile is disabled \(torch._dynamo.config.disable, TORCH_COMPILE_DISABLE=1\)"
    with torch._dynamo.config.patch(disable=True), pytest.warns(HandsDataWarning, match=why):
        src = DeviceWindowSource(sp, "train", "timing", "cpu")
    assert src._human.fused is None
    assert torch._dynamo.config.disable is False


@pytest.mark.parametrize("kernel", KERNELS)
@pytest.mark.parametrize("task", ["trajectory", "rot", "timing"])
def test_device_batches_equal_the_naive_oracle(ds, sp, task, kernel) -> None:
    """The windows recomputed from the dataset with ``fk_naive`` and explicit matrices
    (``test_split``'s oracle), de-normalised: as ``Split.batch`` is checked."""
    dataset = open_dataset(ds)
    w = sp.windows("train", task)
    joints = sp.manifest.options.joints
    idx = _idx(len(w), 6, 5)
    if task == "trajectory":
        src = DeviceTrajectorySource(sp, "train", "cpu", **kernel)
        src.seed_history(idx)
        steps = range(ROLLOUT)
    else:
        wsrc = DeviceWindowSource(sp, "train", task, "cpu", **kernel)
        steps = range(1)
    hm, hs = sp.stats(f"{task}.human")
    for k in steps:
        b = src.batch(idx, k, None) if task == "trajectory" else wsrc.batch(idx)
        for n, i in enumerate(idx.tolist()):
            take, t_o = w.loc[i, "take_id"], int(w.loc[i, "frame"]) + k
            span = np.arange(t_o - T + 1, t_o + (T + 1 if task == "trajectory" else 1))
            human, ee, _, _ = _naive_window(dataset, take, span, t_o, joints)
            if task == "trajectory":
                np.testing.assert_allclose(b["past_human"][n].numpy() * hs, human[:T] - hm, atol=3e-5)
                np.testing.assert_allclose(b["future_human"][n].numpy() * hs, human[T:] - hm, atol=3e-5)
                rm, rs = sp.stats("trajectory.robot")
                np.testing.assert_allclose(b["past_robot"][n].numpy() * rs, ee[:T] - rm, atol=3e-5)
                np.testing.assert_allclose(b["target"][n].numpy() * rs, ee[T] - rm, atol=3e-5)
            else:
                np.testing.assert_allclose(b["human"][n].numpy() * hs, human - hm, atol=3e-5)
            if task == "rot":
                rm, rs = sp.stats("rot.robot")
                np.testing.assert_allclose(b["robot"][n].numpy() * rs, ee - rm, atol=3e-5)
            if task == "timing":
                assert b["label"][n] == w.loc[i, "timing_label"]


# --- memory ----------------------------------------------------------------------------------
def test_memory_a_split_needs_and_the_fit_decision(sp, monkeypatch) -> None:
    assert frame_bytes(29) == 1321 and frame_bytes(69) == 2761 and frame_bytes(29, "timing") == 1116
    s = sp.manifest.train
    for task in ("trajectory", "rot", "timing"):
        want = s.n_frames * frame_bytes(29, task) + s.windows[task] * device_data.WINDOW_BYTES[task]
        assert split_device_bytes(sp, "train", task) == want
    assert fits_device(1 << 50, "cpu")  # the host holds them (as the memory maps' pages would)
    gib = 1 << 30
    monkeypatch.setattr(torch.cuda, "mem_get_info", lambda device=None: (10 * gib, 16 * gib))
    assert fits_device(6 * gib, "cuda:0")  # 6 + a quarter of 16 <= 10 free
    assert not fits_device(6 * gib + 1, "cuda:0")
    monkeypatch.setattr(torch.cuda, "mem_get_info", lambda device=None: (int(1.5 * gib), 2 * gib))
    assert fits_device(gib // 2, "cuda") and not fits_device(gib // 2 + 1, "cuda")  # at least 1 GiB stays free


# --- the epoch loops: no copy between host and device ----------------------------------------
class _Reads:
    """Counts the calls that copy a tensor to the host or wait for its value."""

    NAMES = ("cpu", "numpy", "item", "tolist", "__bool__", "__float__", "__int__")

    def __init__(self, monkeypatch: pytest.MonkeyPatch) -> None:
        self.calls: dict[str, int] = dict.fromkeys(self.NAMES, 0)
        for name in self.NAMES:
            orig = getattr(torch.Tensor, name)

            def counted(t, *a, _orig=orig, _name=name, **kw):
                self.calls[_name] += 1
                return _orig(t, *a, **kw)

            monkeypatch.setattr(torch.Tensor, name, counted)

    def total(self) -> int:
        return sum(self.calls.values())


@pytest.mark.parametrize("task", ["trajectory", "rot", "timing"])
def test_an_epoch_reads_the_device_once(sp, task, monkeypatch) -> None:
    """Within an epoch nothing is copied to the host and nothing waits for a value: the only
    read is the epoch's losses (one ``tolist``). A planted ``.item()`` per step fails this."""
    cfg = _cfg(stage1=2, stage2=3, rot=3, timing=3)
    lay = split_layout(sp)
    if task == "trajectory":
        src = DeviceTrajectorySource(sp, "train", "cpu", steps=ROLLOUT)
        svae, lc = build_trajectory(lay, cfg, 0)
    else:
        wsrc = DeviceWindowSource(sp, "train", task, "cpu")
        model = build_rot(lay, cfg, 0) if task == "rot" else build_timing(lay, cfg, 0)
    epochs: list[EpochLog] = []
    reads = _Reads(monkeypatch)
    at_epoch: list[int] = []
    on_epoch = lambda rec: (epochs.append(rec), at_epoch.append(reads.total()))  # noqa: E731
    if task == "trajectory":
        train_trajectory(svae, lc, src, RunSpec(cfg, lay), on_epoch)
    elif task == "rot":
        train_rot(model, wsrc, RunSpec(cfg, lay), on_epoch)
    else:
        train_timing(model, wsrc, RunSpec(cfg, lay), on_epoch)
    monkeypatch.undo()
    assert len(epochs) == (5 if task == "trajectory" else 3)
    assert all(r.steps > 1 for r in epochs)  # several steps an epoch: a read per step would show
    assert reads.calls["tolist"] == len(epochs) and reads.total() == len(epochs), reads.calls
    assert at_epoch == list(range(1, len(epochs) + 1))  # one read in each epoch
    assert all(np.isfinite(r.loss) for r in epochs)


def test_epoch_losses_are_the_mean_of_the_step_losses(sp) -> None:
    from hands_data.models.training import epoch_means

    steps = [StepLosses(torch.tensor(1.0), torch.tensor(0.5), None), StepLosses(torch.tensor(2.0), None, None),
             StepLosses(3.0)]
    assert epoch_means(steps) == (2.0, 0.5, None)
    assert epoch_means([]) == (0.0, None, None)


def test_rollout_with_a_device_source_keeps_the_history_on_its_device(sp) -> None:
    src = DeviceTrajectorySource(sp, "train", "cpu")
    idx = epoch_batches(len(src), 8, torch.Generator().manual_seed(0), src.index_device)[0]
    assert idx.device == src.index_device
    outs = []

    def step(b):
        outs.append(b["target"] + 0.5)
        return outs[-1], StepLosses(torch.zeros(()))

    _, hist = rollout_train(src, idx, ROLLOUT, 1.0, torch.Generator(device="cpu").manual_seed(0), step)
    want = torch.stack([src.to_world(idx, k, outs[k]) for k in range(ROLLOUT)], dim=1)
    torch.testing.assert_close(hist[:, -ROLLOUT:], want)


# --- determinism and resume with the device sources ------------------------------------------
def _state(m: torch.nn.Module) -> dict[str, torch.Tensor]:
    return {k: v.detach().clone() for k, v in m.state_dict().items()}


def _same(a: dict, b: dict) -> bool:
    return a.keys() == b.keys() and all(torch.equal(a[k], b[k]) for k in a)


class Kill(Exception):
    pass


def _train(sp, seed: int, *, device: str = "cpu", checkpoint: Path | None = None, resume: bool = False,
           kill_at: tuple[int, int] | None = None) -> tuple[dict, dict, list[EpochLog]]:
    cfg = _cfg()
    lay = split_layout(sp)
    svae, lc = build_trajectory(lay, cfg, 100 + seed if resume else seed)  # a resume's weights come from the file

    def on_epoch(rec: EpochLog) -> None:
        if (rec.stage, rec.epoch) == kill_at:
            raise Kill

    log = train_trajectory(svae, lc, DeviceTrajectorySource(sp, "train", device, steps=ROLLOUT),
                           RunSpec(cfg, lay, seed=seed, checkpoint=checkpoint, resume=resume, device=device), on_epoch)
    return _state(svae), _state(lc), log


def test_same_seed_same_weights_with_device_sources(sp) -> None:
    a, b, c = _train(sp, 3), _train(sp, 3), _train(sp, 4)
    assert _same(a[0], b[0]) and _same(a[1], b[1])
    assert [r.loss for r in a[2]] == [r.loss for r in b[2]]
    assert not _same(a[1], c[1])


def _strip(log: list[EpochLog]) -> list[tuple]:
    return [(r.model, r.stage, r.epoch, r.lr, r.loss, r.rec, r.kl, r.steps) for r in log]


def test_resume_equals_an_uninterrupted_run_and_moves_between_devices(sp, tmp_path) -> None:
    want = _train(sp, 7)
    ck = tmp_path / "traj.safetensors"
    with pytest.raises(Kill):
        _train(sp, 7, checkpoint=ck, kill_at=(1, 1))
    meta = read_checkpoint(ck).meta
    assert meta["draw_device"] == "cpu" and "rng/draw" in read_checkpoint(ck).tensors
    # the same kind of device under another name: the draw generator's state carries over
    got = _train(sp, 7, device="cpu:0", checkpoint=ck, resume=True)
    assert _same(got[0], want[0]) and _same(got[1], want[1]) and _strip(got[2]) == _strip(want[2])

    # a checkpoint written on another kind of device (its draw generator's state means nothing
    # here): the run resumes, the draws restarted from (seed, stage, epoch), the same way each time
    ck2 = tmp_path / "other.safetensors"
    with pytest.raises(Kill):
        _train(sp, 7, checkpoint=ck2, kill_at=(1, 1))
    full = read_checkpoint(ck2)
    runs = []
    for name in ("a", "b"):
        moved = tmp_path / f"{name}.safetensors"
        write_checkpoint(moved, {}, {**full.meta, "draw_device": "cuda"}, tensors=full.tensors)
        runs.append(_train(sp, 7, checkpoint=moved, resume=True))
    assert _same(runs[0][0], runs[1][0]) and _same(runs[0][1], runs[1][1]) and _strip(runs[0][2]) == _strip(runs[1][2])
    assert [(r.stage, r.epoch) for r in runs[0][2]] == [(r.stage, r.epoch) for r in want[2]]
    assert _strip(runs[0][2])[:1] == _strip(want[2])[:1]  # the epoch before the move is the file's


def test_optimizer_state_goes_to_the_parameters_device() -> None:
    """A checkpoint's optimiser tensors (CPU) are restored onto parameters on another device
    (``meta`` stands in for an accelerator here)."""
    lin = torch.nn.Linear(3, 2)
    opt = torch.optim.Adam(lin.parameters(), lr=1e-3)
    lin(torch.ones(1, 3)).sum().backward()
    opt.step()
    tensors, groups = optimizer_tensors("o", opt)

    class Ck:
        pass

    ck = Ck()
    ck.tensors, ck.meta, ck.path = tensors, {"optim": {"o": groups}}, None  # type: ignore[attr-defined]
    moved = torch.nn.Linear(3, 2, device="meta")
    opt2 = torch.optim.Adam(moved.parameters(), lr=1e-3)
    optimizer_from_tensors(ck, "o", opt2)  # type: ignore[arg-type]
    for p in moved.parameters():
        assert opt2.state[p]["exp_avg"].device.type == "meta"
        assert opt2.state[p]["exp_avg_sq"].device.type == "meta"


# --- the device checks -----------------------------------------------------------------------
def test_device_checks(monkeypatch) -> None:
    assert check_device("cpu") == "cpu"
    with pytest.raises(RunError, match="unknown device 'gpu'"):
        check_device("gpu")
    with pytest.raises(RunError, match="unknown device 'cuda:x'"):
        check_device("cuda:x")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    with pytest.raises(RunError, match="sees no CUDA device"):
        check_device("cuda")
    with pytest.raises(RunError, match="sees no CUDA device"):
        check_device("cuda:0")
    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    assert check_device("cuda") == "cuda" and check_device("cuda:1") == "cuda:1"
    with pytest.raises(RunError, match=r"device 'cuda:2': this machine has 2 CUDA devices \(cuda:0 \.\. cuda:1\)"):
        check_device("cuda:2")
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 1)
    with pytest.raises(RunError, match=r"has 1 CUDA device \("):
        check_device("cuda:1")


def test_a_missing_device_is_one_line_and_exit_2(sp, tmp_path, monkeypatch) -> None:
    from hands_data.cli import commands  # noqa: F401  (registers the commands)
    from hands_data.cli.app import app

    monkeypatch.setattr(torch.cuda, "is_available", lambda: True)
    monkeypatch.setattr(torch.cuda, "device_count", lambda: 2)
    out = tmp_path / "run"
    r = CliRunner().invoke(app, ["train-reference", "rot", "--split", str(sp.path), "--out", str(out),
                                 "--device", "cuda:5"])
    assert r.exit_code == 2, r.output
    assert r.output.strip().count("\n") == 0 and "this machine has 2 CUDA devices" in r.output
    assert not out.exists()
    monkeypatch.setattr(torch.cuda, "is_available", lambda: False)
    r = CliRunner().invoke(app, ["train-reference", "rot", "--split", str(sp.path), "--out", str(out),
                                 "--device", "cuda"])
    assert r.exit_code == 2 and r.output.strip().count("\n") == 0 and "sees no CUDA device" in r.output
