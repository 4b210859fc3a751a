"""The top-level API: every name in ``hands_data.__all__`` exists, and the functions the issues
name are reachable as ``hands_data.<name>`` and are the submodules' own."""

from __future__ import annotations

import hands_data
from hands_data import handovers, sync
from hands_data.io import annotations, audio, transcripts


def test_all_names_exist() -> None:
    missing = [n for n in hands_data.__all__ if not hasattr(hands_data, n)]
    assert not missing
    assert len(set(hands_data.__all__)) == len(hands_data.__all__)


def test_sync_api_at_top_level() -> None:
    assert hands_data.detect_audio_claps is sync.detect_audio_claps
    assert hands_data.find_claps is sync.find_claps
    assert hands_data.read_audio is audio.read_audio
    assert hands_data.detect_motion_claps is sync.detect_motion_claps
    assert hands_data.synchronize is sync.synchronize
    assert hands_data.SyncResult is sync.SyncResult
    assert hands_data.read_annotations is annotations.read_annotations
    assert hands_data.read_transcript is transcripts.read_transcript
    assert hands_data.transfer_region is handovers.transfer_region
