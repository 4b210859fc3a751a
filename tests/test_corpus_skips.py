"""A missing real-file corpus skips with one wording, from conftest, that names the folder
looked in."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from .conftest import corpus_params, corpus_skip_reason, require_corpus


def test_corpus_skip_names_the_folder_it_looked_in(monkeypatch, tmp_path):
    monkeypatch.setenv("HANDS_DATA_CORPUS", str(tmp_path / "nowhere"))
    reason = corpus_skip_reason("bvh")
    assert str(tmp_path / "nowhere") in reason and "bvh/" in reason
    [param] = corpus_params("bvh", ".bvh")
    assert param.marks[0].kwargs["reason"] == reason
    with pytest.raises(pytest.skip.Exception, match="nowhere"):
        require_corpus("fbx")
    # one wording: no test file spells its own
    tests = Path(__file__).parent
    for p in tests.glob("*.py"):
        if p.name not in ("conftest.py", Path(__file__).name):
            assert "corpus not found" not in p.read_text(), p.name
    assert os.environ["HANDS_DATA_CORPUS"].endswith("nowhere")
