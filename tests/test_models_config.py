"""Model run configuration: presets as the spec writes them, files, refusal of unknown keys."""

from __future__ import annotations

import json
import pickle
import re
import sys
from pathlib import Path

import pytest

torch = pytest.importorskip("torch", reason="the models extra (torch) is not installed")
pytest.importorskip("safetensors", reason="the models extra (safetensors) is not installed")

from hands_data.errors import ModelConfigError  # noqa: E402
from hands_data.models.config import (  # noqa: E402
    LATENTS,
    PRESETS,
    ModelsConfig,
    config_json,
    load_config,
    preset,
    resolve_config,
    saved_config,
    set_split_keys,
    with_split_keys,
)

# The spec's §10 default config, verbatim.
SPEC_10 = """\
common:  {fps: 25, T: 25, joints: body29, up_axis: y, canonical: heading_last_observed,
          split: {test_pairs: auto_last2, seed: 0}, batch: 64, threads: auto}
svae:    {Z: 32, hidden: 256, experts: 6, gate_hidden: 64, blend: output, init: linear_per_expert,
          predict_delta: false, l: 10,
          stage1: {epochs: 140, recon_only: 10, beta: 0.1, ramp: [1, 50], lr: [1e-4, 1e-7], lr_decay_start: 50},
          stage2: {epochs: 250, kl_only: 50, kl: q_given_future||p_lc, freeze: [encoder, decoder],
                   sampling_p: 1.0, lr: [1e-4, 1e-7], lr_decay_start: 50},
          lc: {d_model: 128, heads: 4, mlp: [256, 256]},
          eval: {latent: lc_mean, frames: events, ar: per_event_from_onset, mae: l2_cm}}
rot:     {Z: 16, hidden: [256, 256], beta: 0.1, epochs: 250, lr: 1e-4, anchor: approach, test_z: zero}
timing:  {hidden: [128, 128], epochs: 500, lr: 1e-3, threshold: 0.6, label: approach, tol_frames: 12, debounce: 1}
importance: {inputs: normalised, output: prob, svae_through_lc: true}
baseline: {kf: {sigma_a: 2.0, sigma_m: 0.005, q_model: discrete_white_noise}, k_pred: 5,
           region: {radius: 0.20, centre: train_mean_palm_at_transfer, k_enter: 3},
           stop_distance: 0.12, v_max: 0.6}
"""


#: The spec's keys that would change nothing here (config.RETIRED_KEYS), as SPEC_10 writes them.
SPEC_10_RETIRED = ("split: {test_pairs: auto_last2, seed: 0}, ",
                   "           region: {radius: 0.20, centre: train_mean_palm_at_transfer, k_enter: 3},\n")


def _spec_10_without_retired_keys() -> str:
    text = SPEC_10
    for retired in SPEC_10_RETIRED:
        assert retired in text
        text = text.replace(retired, "")
    return text


def test_paper_preset_is_the_spec_default_config(tmp_path: Path) -> None:
    """The spec's §10 config less the keys that changed nothing (refused, see below) is the
    paper preset, but for ``svae.eval.latent``: the spec names one latent, the preset evaluates all three."""
    pytest.importorskip("yaml", reason="PyYAML is not installed (it comes with the dev extra)")
    f = tmp_path / "paper.yaml"
    f.write_text(SPEC_10)
    with pytest.raises(ModelConfigError, match=r"key common\.split: unknown key .*; and 1 more unknown key$"):
        load_config(f)  # common.split and baseline.region
    f.write_text(_spec_10_without_retired_keys())
    spec = load_config(f)
    assert spec.svae.eval.latent == ("lc_mean",) and preset("paper").svae.eval.latent == LATENTS
    dumped = spec.model_dump()
    dumped["svae"]["eval"]["latent"] = LATENTS
    assert ModelsConfig.model_validate(dumped) == preset("paper")
    p = preset("paper")
    assert (p.common.T, p.common.batch, p.svae.Z, p.svae.experts, p.svae.l) == (25, 64, 32, 6, 10)
    assert (p.svae.stage1.epochs, p.svae.stage1.lr, p.svae.stage2.epochs) == (140, (1e-4, 1e-7), 250)
    assert (p.rot.Z, p.timing.threshold, p.timing.tol_frames) == (16, 0.6, 12)


def test_smoke_preset_values() -> None:
    """Small widths and one epoch of each phase (both SVAE stages, the LC's KL-only and rollout
    phases), batches of 32; no window or rollout: those are the split's."""
    s = preset("smoke")
    assert (s.common.batch, s.common.threads) == (32, 1)
    sv = s.svae
    assert (sv.Z, sv.hidden, sv.experts, sv.gate_hidden) == (4, 16, 3, 8)
    assert (sv.stage1.epochs, sv.stage1.recon_only, sv.stage1.ramp, sv.stage1.lr_decay_start) == (1, 0, (1, 1), 0)
    assert (sv.stage2.epochs, sv.stage2.kl_only, sv.stage2.sampling_p) == (2, 1, 0.5)
    assert (sv.lc.d_model, sv.lc.heads) == (16, 2)
    assert (s.rot.Z, s.rot.hidden, s.rot.epochs) == (4, (32, 32), 3)
    assert (s.timing.hidden, s.timing.epochs, s.timing.tol_frames) == ((32, 32), 5, 3)


@pytest.mark.parametrize("name", sorted(PRESETS))
def test_presets_leave_the_window_and_rollout_to_the_split(name: str) -> None:
    assert set_split_keys(preset(name)) == {}
    assert "T" not in PRESETS[name].get("common", {}) and "l" not in PRESETS[name].get("svae", {})
    # until resolved, the unset keys read the paper's values (hands-data split's defaults)
    assert (preset(name).common.T, preset(name).svae.l) == (25, 10)
    fitted = with_split_keys(preset(name), window=7, rollout=4)
    assert (fitted.common.T, fitted.svae.l) == (7, 4)
    assert set_split_keys(fitted) == {"common.T": 7, "svae.l": 4}  # resolved: both set, kept when resolved again
    assert with_split_keys(fitted, window=9, rollout=9) == fitted
    # nothing else changes
    assert fitted.model_dump(exclude={"common": {"T"}, "svae": {"l"}}) == \
        preset(name).model_dump(exclude={"common": {"T"}, "svae": {"l"}})


@pytest.mark.parametrize(("data", "given"), [
    ({"common": {"T": 25}}, {"common.T": 25}),  # set, even to the default value
    ({"preset": "smoke", "svae": {"l": 3}}, {"svae.l": 3}),
    ({"preset": "smoke", "common": {"T": 5}, "svae": {"l": 3}}, {"common.T": 5, "svae.l": 3}),
    ({"preset": "paper", "common": {"batch": 8}}, {}),
])
def test_a_file_that_names_T_or_l_sets_it(tmp_path: Path, data: dict, given: dict) -> None:
    f = tmp_path / "c.json"
    f.write_text(json.dumps(data))
    c = load_config(f)
    assert set_split_keys(c) == given
    fitted = with_split_keys(c, window=6, rollout=2)
    assert (fitted.common.T, fitted.svae.l) == (given.get("common.T", 6), given.get("svae.l", 2))


def test_a_saved_config_sets_every_key() -> None:
    """config.json and a checkpoint hold the resolved config: read back, T and l are set."""
    fitted = with_split_keys(preset("smoke"), window=6, rollout=2)
    back = saved_config(json.loads(config_json(fitted)))
    assert back == fitted and set_split_keys(back) == {"common.T": 6, "svae.l": 2}


def test_a_window_no_model_takes_is_refused() -> None:
    with pytest.raises(ModelConfigError, match="common.T"):
        with_split_keys(preset("smoke"), window=1, rollout=3)


def test_json_file_with_preset_overrides(tmp_path: Path) -> None:
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"preset": "smoke", "svae": {"Z": 8, "stage1": {"epochs": 7}}}))
    c = load_config(f)
    assert c.svae.Z == 8 and c.svae.stage1.epochs == 7
    assert c.svae.stage1.recon_only == 0 and c.common.batch == 32  # the rest is the smoke preset
    assert set_split_keys(c) == {}  # T and l: the split's
    assert resolve_config(f) == c
    assert resolve_config("smoke") == preset("smoke")
    # canonical JSON round-trips
    assert ModelsConfig.model_validate(json.loads(config_json(c))) == c


@pytest.mark.parametrize(
    ("data", "key"),
    [
        ({"svae": {"stage1": {"epoch": 3}}}, "svae.stage1.epoch"),
        ({"comon": {}}, "comon"),
        ({"timing": {"tol": 3}}, "timing.tol"),
        ({"baseline": {"kf": {"sigma": 1}}}, "baseline.kf.sigma"),
        # settings of the spec that changed nothing, so are not keys (config.RETIRED_KEYS)
        ({"common": {"split": {"test_pairs": "auto_last2", "seed": 0}}}, "common.split"),
        ({"timing": {"onset_window": 12}}, "timing.onset_window"),
        ({"baseline": {"region": {"radius": 0.2, "k_enter": 3}}}, "baseline.region"),
        ({"preset": "smoke", "timing": {"onset_window": 3}}, "timing.onset_window"),
    ],
)
def test_unknown_key_is_refused_naming_it(tmp_path: Path, data: dict, key: str) -> None:
    f = tmp_path / "c.json"
    f.write_text(json.dumps(data))
    with pytest.raises(ModelConfigError, match=r"c\.json, key " + re.escape(key) + ": unknown key") as e:
        load_config(f)
    assert e.value.key == key
    assert pickle.loads(pickle.dumps(e.value)).key == key


def test_unknown_key_in_yaml_lists_the_allowed_ones(tmp_path: Path) -> None:
    pytest.importorskip("yaml", reason="PyYAML is not installed (it comes with the dev extra)")
    f = tmp_path / "c.yaml"
    f.write_text("preset: smoke\nrot: {Z: 4, hiden: [8]}\n")
    with pytest.raises(ModelConfigError, match=r"key rot\.hiden: unknown key \(allowed here: .*hidden"):
        load_config(f)


@pytest.mark.parametrize(
    ("data", "key", "message"),
    [
        ({"svae": {"Z": 0}}, "svae.Z", "greater than or equal to 1"),
        ({"svae": {"lc": {"d_model": 10, "heads": 4}}}, "svae.lc", "not a multiple of heads"),
        ({"svae": {"stage1": {"epochs": 40}}}, "svae.stage1", "lr_decay_start .50. must be below epochs .40."),
        ({"svae": {"stage2": {"freeze": ["encoder"]}}}, "svae.stage2", "only .encoder, decoder."),
        ({"timing": {"threshold": 1.5}}, "timing.threshold", "less than 1"),
        ({"svae": {"blend": "fancy"}}, "svae.blend", "'output' or 'weight'"),
        ({"preset": "huge"}, "preset", "unknown preset 'huge'"),
        ({"preset": ["smoke"]}, "preset", r"unknown preset \['smoke'\]"),
        ({"svae": {"lc": {"mlp": list(range(-1, 5000))}}}, "svae.lc.mlp.0", r"found -1\)"),
        ({"svae": {"Z": list(range(5000))}}, "svae.Z", r"found \[0, 1, 2, .{40,80}\.\.\.\)$"),
    ],
)
def test_bad_values_name_the_key(tmp_path: Path, data: dict, key: str, message: str) -> None:
    f = tmp_path / "c.json"
    f.write_text(json.dumps(data))
    with pytest.raises(ModelConfigError, match=message) as e:
        load_config(f)
    assert e.value.key == key


@pytest.mark.parametrize(
    ("name", "content", "message"),
    [
        ("c.json", "{", "line 1: invalid JSON"),
        ("c.json", "[1, 2]", "expected a mapping at the top, found list"),
        ("c.toml", "a = 1", r"expected a \.json, \.yaml or \.yml config file"),
        ("missing.json", None, "cannot be read"),
    ],
)
def test_unreadable_files(tmp_path: Path, name: str, content: str | None, message: str) -> None:
    f = tmp_path / name
    if content is not None:
        f.write_text(content)
    with pytest.raises(ModelConfigError, match=message):
        load_config(f)


def test_yaml_without_pyyaml_asks_for_json(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setitem(sys.modules, "yaml", None)  # import yaml now raises ImportError
    f = tmp_path / "c.yaml"
    f.write_text("preset: smoke\n")
    with pytest.raises(ModelConfigError, match="PyYAML, which is not installed; write the config as JSON"):
        load_config(f)


def test_unknown_preset_name() -> None:
    with pytest.raises(ModelConfigError, match="unknown preset 'tiny'"):
        preset("tiny")


@pytest.mark.parametrize(("data", "key"), [
    ({"rot": {"anchor": "onset"}}, "rot.anchor"),
    ({"timing": {"label": "onset_window"}}, "timing.label"),
    ({"rot": {"lr": float("inf")}}, "rot.lr"),
    ({"common": {"seed": 2**64}}, "common.seed"),
    ({"common": {"threads": 10**11}}, "common.threads"),
])
def test_values_nothing_would_honour_are_refused(tmp_path: Path, data: dict, key: str) -> None:
    """Windows the split does not build, numbers no optimiser or generator can take: refused,
    naming the key, rather than accepted and ignored (or failing inside torch)."""
    f = tmp_path / "c.json"
    f.write_text(json.dumps(data))
    with pytest.raises(ModelConfigError, match=r"c\.json, key " + re.escape(key)):
        load_config(f)


@pytest.mark.parametrize(("given", "latents"), [
    ("posterior_mean", ("posterior_mean",)),
    (["zero", "lc_mean"], ("lc_mean", "zero")),  # in the order evaluate reports them
    (list(LATENTS), LATENTS),
])
def test_eval_latent_is_one_name_or_a_list(tmp_path: Path, given: object, latents: tuple[str, ...]) -> None:
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"preset": "smoke", "svae": {"eval": {"latent": given}}}))
    c = load_config(f)
    assert c.svae.eval.latent == latents
    assert preset("smoke").svae.eval.latent == LATENTS  # by default every latent
    assert ModelsConfig.model_validate(json.loads(config_json(c))) == c


@pytest.mark.parametrize(("given", "message"), [
    ([], "at least 1 item"),
    (["zero", "zero"], "named twice"),
    ("mean", "'lc_mean', 'posterior_mean' or 'zero'"),
])
def test_bad_eval_latents_are_refused(tmp_path: Path, given: object, message: str) -> None:
    f = tmp_path / "c.json"
    f.write_text(json.dumps({"svae": {"eval": {"latent": given}}}))
    with pytest.raises(ModelConfigError, match=r"key svae\.eval\.latent.*" + message):
        load_config(f)


def test_a_config_saved_by_an_earlier_version_is_read_as_it_ran() -> None:
    """A checkpoint's config written before the settings that changed nothing were removed:
    they are dropped, and its one-name ``svae.eval.latent`` (which evaluate ignored) reads as
    every latent, so the run evaluates as it did."""
    old = json.loads(config_json(preset("smoke")))
    old["common"]["split"] = {"test_pairs": "auto_last2", "seed": 0}
    old["timing"]["onset_window"] = 12
    old["baseline"]["region"] = {"radius": 0.2, "centre": "train_mean_palm_at_transfer", "k_enter": 3}
    old["svae"]["eval"]["latent"] = "lc_mean"
    assert saved_config(old) == preset("smoke")
    assert saved_config(json.loads(config_json(preset("smoke")))) == preset("smoke")
    one = json.loads(config_json(preset("smoke")))
    one["svae"]["eval"]["latent"] = ["zero"]  # how this version saves a choice: kept
    assert saved_config(one).svae.eval.latent == ("zero",)
    old["svae"]["stage9"] = {}  # anything else unknown is still refused
    with pytest.raises(ValueError, match="stage9"):
        saved_config(old)
