"""Fuzzing every reader of untrusted input: a mutated or random file is read or refused with a
``HandsDataError``; no other exception, no NumPy warning, no crash (``docs/fuzzing.md``).

The readers of the analysis half are targets too: a models config (YAML and JSON), a joints
list, ``split.json``, ``run.json`` and a checkpoint's safetensors header.

Bounded in the suite: ``HANDS_DATA_FUZZ_EXAMPLES`` inputs per reader (default 40). Longer
runs: ``HANDS_DATA_FUZZ_EXAMPLES=5000 pytest tests/test_fuzz.py``, or the coverage-guided
``benchmarks/fuzz_atheris.py``.
"""

from __future__ import annotations

import importlib.util
import os
import shutil
from pathlib import Path

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from .fuzz.mutate import mutated
from .fuzz.targets import Target, make_targets, run_target

EXAMPLES = int(os.environ.get("HANDS_DATA_FUZZ_EXAMPLES", "40"))



@pytest.fixture(scope="module")
def targets(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Target]:
    return {t.name: t for t in make_targets(tmp_path_factory.mktemp("fuzz-seeds"))}


NAMES = [
    "bvh", "bvh_lenient", "fbx_binary", "fbx_ascii", "wav", "wav_float", "annotations_csv", "annotations_eaf",
    "holder_csv", "srt", "vtt", "transcript_csv", "index_csv", "index_json", "take_json",
    "config_yaml", "config_json", "joints_list", "split_json", "run_json",
    # a checkpoint's seed is written with torch (the models extra)
    *(["checkpoint_header"] if importlib.util.find_spec("torch") is not None else []),
]


def test_every_seed_reads(targets: dict[str, Target], tmp_path: Path) -> None:
    """The seeds are valid files (so that the mutations start from the readers' good path)."""
    assert sorted(targets) == sorted(NAMES)
    for t in targets.values():
        d = tmp_path / t.name
        d.mkdir()
        assert run_target(t, t.seed, d) == "read", t.name


@pytest.mark.parametrize("name", NAMES)
def test_mutated_input_is_read_or_refused(name: str, targets: dict[str, Target],
                                          tmp_path_factory: pytest.TempPathFactory) -> None:
    target = targets[name]
    base = tmp_path_factory.mktemp(f"fuzz-{name}")
    outcomes: dict[str, int] = {}

    @settings(max_examples=EXAMPLES, deadline=None, database=None,
              suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
    @given(data=st.data())
    def run(data: st.DataObject) -> None:
        blob = data.draw(mutated(target.seed), label="file")
        folder = base / "case"
        shutil.rmtree(folder, ignore_errors=True)
        folder.mkdir()
        outcome = run_target(target, blob, folder)
        outcomes[outcome] = outcomes.get(outcome, 0) + 1

    run()
    print(f"fuzz {name}: {sum(outcomes.values())} inputs, {dict(sorted(outcomes.items()))}")
    assert sum(outcomes.values()) >= min(EXAMPLES, 10)


# ---------------------------------------------------------------------------------------------
# what the fuzzers found, replayed (each was an exception other than a HandsDataError)
# ---------------------------------------------------------------------------------------------
def test_found_an_index_row_with_more_cells_than_the_header(tmp_path: Path) -> None:
    """atheris, index_csv: the extra cells (csv's None key) broke the unknown-columns message."""
    from hands_data.errors import IndexFileError
    from hands_data.pipeline.discovery import discover

    (tmp_path / "index.csv").write_text("take_id,primary_motion,robot_participant\nt0,a.bvh,P02,x,y\n")
    with pytest.raises(IndexFileError, match=r"index.csv, entry row 1: 2 cell\(s\) more than the header"):
        discover(tmp_path)


def test_found_an_index_path_too_long_for_the_file_system(tmp_path: Path) -> None:
    """atheris, index_json: a 300-character file name was a raw OSError (ENAMETOOLONG)."""
    import json

    from hands_data.errors import IndexFileError
    from hands_data.pipeline.discovery import discover

    (tmp_path / "index.json").write_text(json.dumps([{"take_id": "t1", "primary_motion": "}" * 300 + ".bvh"}]))
    with pytest.raises(IndexFileError, match=r"item 1: primary_motion '}}}.*characters\): "
                                             r"not a usable path \(File name too long\)"):
        discover(tmp_path)


def test_found_float_samples_whose_sum_overflows(tmp_path: Path) -> None:
    """hypothesis, wav_float: finite samples near float32's limit gave NumPy overflow warnings
    (the finite check's sum, then the mono mix); see also test_crash_safety."""
    from scipy.io import wavfile

    wavfile.write(tmp_path / "loud.wav", 8000, np.full((2000, 2), 3.0e38, dtype=np.float32))
    target = next(t for t in make_targets(tmp_path / "seeds", analysis=False) if t.name == "wav_float")
    folder = tmp_path / "case"
    folder.mkdir()
    assert run_target(target, (tmp_path / "loud.wav").read_bytes(), folder) == "read"


@pytest.mark.parametrize("name", ["take.json", "index.json", "dataset.json"])
def test_found_a_json_integer_of_too_many_digits(tmp_path: Path, name: str) -> None:
    """hypothesis, take_json: an integer of over 4,300 digits is a ValueError of json.loads
    that is not a JSONDecodeError (Python's int-string limit); the same in every JSON reader."""
    from hands_data.errors import HandsDataError
    from hands_data.pipeline.discovery import discover
    from hands_data.store.dataset import read_manifest

    big = "1" * 5000
    if name == "take.json":
        take = tmp_path / "P01-P02" / "mount-mic"
        take.mkdir(parents=True)
        for f in ("primary.bvh", "robot.bvh"):
            (take / f).touch()
        (take / "take.json").write_text('{"repetition": ' + big + "}")
        (t,) = discover(tmp_path)
        assert t.problem is not None and "take.json: invalid JSON (Exceeds the limit" in str(t.problem)
    elif name == "index.json":
        (tmp_path / "index.json").write_text('[{"take_id": ' + big + "}]")
        with pytest.raises(HandsDataError, match="index.json: invalid JSON: Exceeds the limit"):
            discover(tmp_path)
    else:
        (tmp_path / "dataset.json").write_text('{"schema_version": "1.0", "x": ' + big + "}")
        with pytest.raises(HandsDataError, match="dataset.json: invalid JSON .Exceeds the limit"):
            read_manifest(tmp_path)
