"""Fuzz targets: every reader of untrusted input, with a small valid seed file each.

Shared by the hypothesis harness (``tests/test_fuzz.py``, bounded in the suite) and the
atheris entry point (``benchmarks/fuzz_atheris.py``, for long coverage-guided runs); see
``docs/fuzzing.md``. A target takes the bytes of one file and either reads them or raises a
``HandsDataError``; anything else (another exception, a NumPy warning, a crash) is a finding.
"""

from __future__ import annotations

import json
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path

import numpy as np

__all__ = ["Target", "make_targets", "run_target", "INTERESTING"]

N_FRAMES = 50
PERIOD_NS = 40_000_000

#: Tokens a mutation may insert: the grammar's own words and the numbers readers get wrong.
INTERESTING: tuple[bytes, ...] = (
    b"\x00", b"\xff\xfe", b"\xef\xbb\xbf", b"\r\n", b"\n\n", b"\t", b" " * 64, b"{", b"}", b",",
    b'"', b":", b";", b"-->", b"<v ", b"<b>", b"</", b"nan", b"inf", b"-inf", b"1e309",
    b"-1e309", b"1e-320", b"99999999999999999999", b"-1", b"0" * 40, b"1_0", b"\xe2\x80\xa8",
    b"ROOT", b"JOINT", b"End Site", b"OFFSET", b"CHANNELS 6", b"CHANNELS 99999999", b"MOTION",
    b"Frames:", b"Frame Time:", b"WEBVTT", b"NOTE", b"00:00:01,000 --> 00:00:00,500",
    b"hand-over", b"take-back", b"primary", b"robot", b"frame,holder", b"*999999999",
)


@dataclass(frozen=True)
class Target:
    """One reader: the file name it reads (its suffix chooses the format) and a seed."""

    name: str
    filename: str
    seed: bytes
    read: Callable[[Path], object]


def _small_motion(n_frames: int = 6):  # hands_data.domain.motion.Motion
    from tests.factories import captury_motion

    return captury_motion(n_frames, seed=3)


def _seed_files(work: Path) -> dict[str, bytes]:
    """Valid seed files written by the project's own writers (BVH, FBX, WAV) or by hand."""
    from hands_data.io.audio import write_wav
    from hands_data.io.bvh import write_bvh
    from hands_data.io.fbx import write_fbx

    work.mkdir(parents=True, exist_ok=True)
    m = _small_motion()
    write_bvh(m, work / "seed.bvh", unit="mm")
    write_fbx({"primary": m}, work / "seed.fbx")
    from scipy.io import wavfile

    t = np.arange(4000) / 8000.0
    tone = 0.3 * np.sin(2 * np.pi * 440 * t)
    write_wav(work / "seed.wav", (tone * 32767).astype(np.int16), 8000)
    wavfile.write(work / "seed-float.wav", 8000, np.stack([tone, -tone], axis=1).astype(np.float32))
    holder = "frame,holder\n" + "".join(
        f"{f},{'primary' if f < 20 else 'robot'}\n" for f in range(N_FRAMES))
    eaf = (
        '<?xml version="1.0" encoding="UTF-8"?>\n<ANNOTATION_DOCUMENT FORMAT="3.0" VERSION="3.0">'
        '<HEADER TIME_UNITS="milliseconds"/><TIME_ORDER>'
        '<TIME_SLOT TIME_SLOT_ID="ts1" TIME_VALUE="400"/><TIME_SLOT TIME_SLOT_ID="ts2" '
        'TIME_VALUE="1200"/></TIME_ORDER><TIER TIER_ID="handover"><ANNOTATION>'
        '<ALIGNABLE_ANNOTATION ANNOTATION_ID="a1" TIME_SLOT_REF1="ts1" TIME_SLOT_REF2="ts2">'
        "<ANNOTATION_VALUE>hand-over</ANNOTATION_VALUE></ALIGNABLE_ANNOTATION></ANNOTATION></TIER>"
        "</ANNOTATION_DOCUMENT>\n"
    )
    ascii_fbx = (
        "; FBX 7.4.0 project file\nFBXHeaderExtension:  {\n\tFBXVersion: 7400\n}\n"
        "GlobalSettings:  {\n\tProperties70:  {\n\t\tP: \"UnitScaleFactor\", \"double\", "
        "\"Number\", \"\",1\n\t}\n}\nObjects:  {\n\tModel: 1001, \"Model::Hips\", \"LimbNode\" {\n"
        "\t\tProperties70:  {\n\t\t\tP: \"Lcl Translation\", \"Lcl Translation\", \"\", \"A\","
        "0,90,0\n\t\t}\n\t}\n\tModel: 1002, \"Model::Spine\", \"LimbNode\" {\n\t\tProperties70:  {\n"
        "\t\t\tP: \"Lcl Translation\", \"Lcl Translation\", \"\", \"A\",0,10,0\n\t\t}\n\t}\n"
        "\tAnimationCurve: 3001, \"AnimCurve::\", \"\" {\n\t\tKeyTime: *3 {\n\t\t\ta: 0,1924423250,"
        "3848846500\n\t\t}\n\t\tKeyValueFloat: *3 {\n\t\t\ta: 0,1.5,3\n\t\t}\n\t}\n}\n"
        "Connections:  {\n\tC: \"OO\",1001,0\n\tC: \"OO\",1002,1001\n}\n"
    )
    return {
        "bvh": (work / "seed.bvh").read_bytes(),
        "fbx": (work / "seed.fbx").read_bytes(),
        "fbx_ascii": ascii_fbx.encode(),
        "wav": (work / "seed.wav").read_bytes(),
        "wav_float": (work / "seed-float.wav").read_bytes(),
        "annotations_csv": (b"segment,kind,repetition,start_frame,end_frame,transfer_frame\n"
                            b"1,hand-over,1,10,30,22\n2,take-back,1,35,45,40\n"),
        "annotations_eaf": eaf.encode(),
        "holder_csv": holder.encode(),
        "srt": (b"1\n00:00:00,400 --> 00:00:00,900\nprimary: here you go\n\n"
                b"2\n00:00:01,000 --> 00:00:01,600\nthanks\n"),
        "vtt": (b"WEBVTT\n\nNOTE a note\n\n1\n00:00.400 --> 00:00.900 align:start\n"
                b"<v.loud robot>here <b>you</b> go</v>\n\n00:01.000 --> 00:01.600\nprimary: thanks\n"),
        "transcript_csv": b"start_s,end_s,speaker,text\n0.4,0.9,primary,here you go\n1.0,1.6,,thanks\n",
        "index_csv": (b"take_id,primary_motion,robot_motion,activity_id,primary_participant,"
                      b"robot_participant\nt1,a.bvh,b.bvh,mount-mic,P01,P02\n"),
        "index_json": json.dumps([{"take_id": "t1", "primary_motion": "a.bvh", "robot_motion": "b.bvh",
                                   "activity_id": "mount-mic", "transcript": "a.bvh"}]).encode(),
        "take_json": json.dumps({"take_id": "P01-P02_x", "activity_id": "mount-mic",
                                 "actors": {"primary": "primary", "robot": "robot"}}).encode(),
    }


def _read_bvh(p: Path) -> object:
    from hands_data.io.bvh import read_bvh

    return read_bvh(p, threads=1)


def _read_bvh_lenient(p: Path) -> object:
    from hands_data.io.bvh import read_bvh

    return read_bvh(p, lenient=True, threads=1)


def _read_fbx(p: Path) -> object:
    from hands_data.io.fbx import read_fbx

    return read_fbx(p)


def _read_audio(p: Path) -> object:
    from hands_data.io.audio import audio_info, read_audio, read_audio_windows

    audio_info(p)
    read_audio_windows(p, [(0.0, 0.1), (0.3, 10.0)], mono=True)
    return read_audio(p)


def _read_annotations(p: Path) -> object:
    from hands_data.io.annotations import read_annotations

    return read_annotations(p, take_id="t1", frame_period_ns=PERIOD_NS, n_frames=N_FRAMES)


def _read_holder(p: Path) -> object:
    from hands_data.io.annotations import read_holder_csv

    return read_holder_csv(p, n_frames=N_FRAMES)


def _read_cues(p: Path) -> object:
    from hands_data.io.transcripts import read_transcript

    return read_transcript(p, (0.05, 1e-5), take_id="t1")


def _discover_index(p: Path) -> object:
    from hands_data.pipeline.discovery import discover

    for name in ("a.bvh", "b.bvh"):
        (p.parent / name).touch()
    return discover(p.parent)


def _discover_take_json(p: Path) -> object:
    from hands_data.pipeline.discovery import discover

    take = p.parent / "P01-P02" / "mount-mic"
    take.mkdir(parents=True, exist_ok=True)
    for name in ("primary.bvh", "robot.bvh"):
        (take / name).touch()
    (take / "take.json").write_bytes(p.read_bytes())
    takes = discover(p.parent)
    for t in takes:  # a take.json problem fails its take (convert reports it): raise it here
        if t.problem is not None:
            raise t.problem
    return takes


# --- the analysis half: the files a user names or a product holds ----------------------------
_CONFIG_YAML = b"""# a smoke run, two widths changed
preset: smoke
common:
  seed: 3
  batch: 8
svae:
  hidden: 16
  stage1:
    epochs: 4
    lr_decay_start: 2
timing:
  epochs: 2
"""


def _analysis_seeds(work: Path) -> dict[str, bytes]:
    """Seeds of the analysis readers: a config (YAML, JSON), a joints list, a ``split.json`` made
    by ``make_split`` of a small converted session, a ``run.json`` and a checkpoint's header
    (the checkpoint seed needs the models extra; without it that target is left out)."""
    import yaml

    from hands_data.pipeline.conversion import convert
    from hands_data.split import make_split
    from hands_data.store.run_folder import RunManifest, SplitRef
    from hands_data.synth import generate_session

    work.mkdir(parents=True, exist_ok=True)
    seeds = {
        "config_yaml": _CONFIG_YAML,
        "config_json": json.dumps(yaml.safe_load(_CONFIG_YAML), indent=2).encode(),
        "joints": b"# the arm of the robot participant\nRightShoulder\nRightArm\nRightForeArm\nRightHand\n",
    }
    generate_session(work / "session", pairings=4, activities=1, workers=1, audio_rate=8000, repetitions=1,
                     activity_duration_s=(1.0, 1.2), pause_s=(0.2, 0.3))
    report = convert(work / "session", work / "ds", workers=1)
    assert report.ok, report.failed
    made = make_split(work / "ds", name="seed", window=5, rollout=3, stride=3, test_couples=1)
    seeds["split_json"] = (made.path / "split.json").read_bytes()
    run = RunManifest(tool_version="0", torch_version="2.13.0", tasks=["timing"],
                      split=SplitRef(path=str(made.path), name="seed", sha256="0" * 64, test_participants=["P03"]),
                      seed=0, device="cpu", joints=["Hips", "RightHand"], T=5,
                      checkpoints={"timing": "timing.safetensors"})
    seeds["run_json"] = run.model_dump_json(indent=2).encode()
    try:
        import torch

        from hands_data.models.checkpoint import write_checkpoint
    except ImportError:
        return seeds
    write_checkpoint(work / "seed.safetensors", {"net": torch.nn.Linear(2, 2)}, {"task": "timing", "epoch": 1})
    seeds["checkpoint"] = (work / "seed.safetensors").read_bytes()
    return seeds


def _read_config(p: Path) -> object:
    from hands_data.models.config import load_config

    return load_config(p)


def _read_joints(p: Path) -> object:
    from hands_data.split import resolve_joints

    return resolve_joints(p)


def _read_split_json(p: Path) -> object:
    from hands_data.split.manifest import read_split_manifest

    return read_split_manifest(p)


def _read_run_json(p: Path) -> object:
    from hands_data.store.run_folder import read_run_manifest

    (p.parent / "run.json").write_bytes(p.read_bytes())
    return read_run_manifest(p.parent)


def _read_checkpoint_header(p: Path) -> object:
    from hands_data.models.checkpoint import read_checkpoint_meta

    return read_checkpoint_meta(p)


def analysis_targets(work: Path) -> list[Target]:
    """The analysis half's readers with their seeds (written under ``work``)."""
    seeds = _analysis_seeds(work)
    targets = [
        Target("config_yaml", "config.yaml", seeds["config_yaml"], _read_config),
        Target("config_json", "config.json", seeds["config_json"], _read_config),
        Target("joints_list", "joints.txt", seeds["joints"], _read_joints),
        Target("split_json", "split.json", seeds["split_json"], _read_split_json),
        Target("run_json", "run.json.in", seeds["run_json"], _read_run_json),
    ]
    if "checkpoint" in seeds:
        targets.append(Target("checkpoint_header", "c.safetensors", seeds["checkpoint"], _read_checkpoint_header))
    return targets


def make_targets(work: Path, *, analysis: bool = True) -> list[Target]:
    """Every reader with its seed; seeds are written under ``work``. ``analysis``: with the
    analysis half's readers (their seeds convert a small session first, a few seconds)."""
    seeds = _seed_files(work)
    more = analysis_targets(work / "analysis") if analysis else []
    return more + [
        Target("bvh", "x.bvh", seeds["bvh"], _read_bvh),
        Target("bvh_lenient", "x.bvh", seeds["bvh"], _read_bvh_lenient),
        Target("fbx_binary", "x.fbx", seeds["fbx"], _read_fbx),
        Target("fbx_ascii", "x.fbx", seeds["fbx_ascii"], _read_fbx),
        Target("wav", "x.wav", seeds["wav"], _read_audio),
        Target("wav_float", "x.wav", seeds["wav_float"], _read_audio),
        Target("annotations_csv", "annotations.csv", seeds["annotations_csv"], _read_annotations),
        Target("annotations_eaf", "annotations.eaf", seeds["annotations_eaf"], _read_annotations),
        Target("holder_csv", "holder.csv", seeds["holder_csv"], _read_holder),
        Target("srt", "t.srt", seeds["srt"], _read_cues),
        Target("vtt", "t.vtt", seeds["vtt"], _read_cues),
        Target("transcript_csv", "t.csv", seeds["transcript_csv"], _read_cues),
        Target("index_csv", "index.csv", seeds["index_csv"], _discover_index),
        Target("index_json", "index.json", seeds["index_json"], _discover_index),
        Target("take_json", "take.json.in", seeds["take_json"], _discover_take_json),
    ]


def run_target(target: Target, data: bytes, folder: Path) -> str:
    """Write ``data`` as the target's file in ``folder`` (a fresh, empty folder) and read it.

    Returns ``"read"`` or the ``HandsDataError`` subclass's name; raises anything else (a
    finding), NumPy floating-point warnings included.
    """
    import warnings

    from hands_data.errors import HandsDataError

    p = folder / target.filename
    p.write_bytes(data)
    with warnings.catch_warnings():
        warnings.simplefilter("error", RuntimeWarning)  # overflow, invalid value: a finding
        warnings.simplefilter("ignore", UserWarning)  # the lenient readers' HandsDataWarning
        try:
            target.read(p)
        except HandsDataError as e:
            return type(e).__name__
    return "read"
