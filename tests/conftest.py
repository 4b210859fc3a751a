"""Shared fixtures: the real-file corpus (read in place, never copied) and temp folders."""

from __future__ import annotations

import atexit
import os
import shutil
import tempfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]

# The caches that libraries keep under the home folder (matplotlib's config and font cache, Hugging
# Face's, pip's and the other XDG_CACHE_HOME ones), and TorchInductor's compiled kernels (in /tmp
# otherwise), go to a temporary folder of this test session, removed at its end, its
# subprocesses included: the tests write nothing under ~ (README, Tests) and leave no cache.
# Set here, at import, as some test modules import matplotlib while they are collected.
_CACHES = Path(tempfile.mkdtemp(prefix="hands-data-test-caches-"))
atexit.register(shutil.rmtree, _CACHES, ignore_errors=True)
os.environ.update(XDG_CACHE_HOME=str(_CACHES / "xdg"), MPLCONFIGDIR=str(_CACHES / "matplotlib"),
                  HF_HOME=str(_CACHES / "huggingface"), TORCHINDUCTOR_CACHE_DIR=str(_CACHES / "torchinductor"))

_DEFAULT_CORPUS = REPO.parent / "shared" / "corpus"


def corpus_root() -> Path:
    """The folder the corpus is looked for in: ``$HANDS_DATA_CORPUS``, else ``../shared/corpus``
    beside the repo (whether or not it exists)."""
    env = os.environ.get("HANDS_DATA_CORPUS")
    return Path(env) if env else _DEFAULT_CORPUS


def corpus_dir() -> Path | None:
    """The corpus folder (:func:`corpus_root`) when it exists."""
    p = corpus_root()
    return p if p.is_dir() else None


def corpus_skip_reason(kind: str) -> str:
    """The one wording of every skip for a missing corpus: it names the folder looked in."""
    return (f"real-file corpus not found: no {kind}/ in {corpus_root()} (set HANDS_DATA_CORPUS "
            f"to the corpus folder)")


def corpus_files(kind: str, suffix: str) -> list[Path]:
    d = corpus_dir()
    if d is None or not (d / kind).is_dir():
        return []
    return sorted((d / kind).glob(f"*{suffix}"))


def corpus_params(kind: str, suffix: str) -> list:
    """The corpus files to parametrize a test with, or one skipped placeholder (id
    ``no-corpus``) that gives :func:`corpus_skip_reason`, so the reason is the corpus, not an
    empty parameter list."""
    return corpus_files(kind, suffix) or [
        pytest.param(None, id="no-corpus", marks=pytest.mark.skip(reason=corpus_skip_reason(kind)))
    ]


def require_corpus(kind: str) -> Path:
    """Skip the calling test with :func:`corpus_skip_reason` when the corpus folder is absent."""
    d = corpus_dir()
    if d is None or not (d / kind).is_dir():
        pytest.skip(corpus_skip_reason(kind))
    return d / kind


# ---------------------------------------------------------------------------------------------
# synthetic sessions: one session-scoped factory, each session generated (and converted) once
# ---------------------------------------------------------------------------------------------
#: The session most tests share: 2 pairings (one couple, both role orders) x 2 activities, 2
#: repetitions of short activities, 16 kHz audio.
STANDARD_SESSION: dict[str, object] = dict(
    pairings=2, activities=2, seed=11, repetitions=2, activity_duration_s=(1.0, 2.0),
    pause_s=(0.3, 0.6), audio_rate=16000,
)

#: The smaller takes of the split, export, training and stats tests: 4 pairings (2 couples, both
#: role orders, the fewest a couple split can hold one out of) x 2 activities, 2 repetitions of
#: shorter activities with shorter pauses, 8 kHz audio. Tests that need more couples or fewer
#: activities override a key (``synthetic.converted(SMALL_SESSION, pairings=6)``).
SMALL_SESSION: dict[str, object] = dict(
    pairings=4, activities=2, seed=0, repetitions=2, activity_duration_s=(1.0, 1.5),
    pause_s=(0.2, 0.4), audio_rate=8000,
)


class SyntheticSessions:
    """Synthetic export folders and their conversions, made once per test session.

    A recipe is a dict of ``hands_data.synth.generate_session`` parameters
    (:data:`STANDARD_SESSION` when none is given, :data:`SMALL_SESSION`, ...) with keyword
    overrides on top. ``session(recipe, **overrides)`` is the generated folder for those
    parameters; ``converted(recipe, **overrides)`` is that folder converted
    (``hands_data.open_dataset`` of it). Each distinct set of parameters is generated once and
    converted once per test session, and both folders are shared: a test that changes files
    works on ``session_copy`` / ``dataset_copy`` (a copy of the dataset does not find its
    source, which it records relative to itself).
    """

    def __init__(self, base: Path) -> None:
        self._base = base
        self._sessions: dict[str, Path] = {}
        self._datasets: dict[str, Path] = {}

    @staticmethod
    def params(recipe: dict[str, object] | None = None, /, **overrides: object) -> dict[str, object]:
        """The recipe's parameters (default :data:`STANDARD_SESSION`) with ``overrides``."""
        return {**(STANDARD_SESSION if recipe is None else recipe), **overrides}

    @staticmethod
    def _key(params: dict[str, object]) -> str:
        return repr(sorted(params.items()))

    def session(self, recipe: dict[str, object] | None = None, /, **overrides: object) -> Path:
        from hands_data.synth import generate_session

        params = self.params(recipe, **overrides)
        key = self._key(params)
        if key not in self._sessions:
            out = self._base / f"session-{len(self._sessions)}"
            generate_session(out, workers=1, **params)  # type: ignore[arg-type]
            self._sessions[key] = out
        return self._sessions[key]

    def converted(self, recipe: dict[str, object] | None = None, /, **overrides: object):  # Dataset
        from hands_data.pipeline.conversion import convert
        from hands_data.store.dataset import open_dataset

        params = self.params(recipe, **overrides)
        key = self._key(params)
        if key not in self._datasets:
            out = self._base / f"dataset-{len(self._datasets)}"
            report = convert(self.session(params), out, workers=1)
            assert report.ok, report.failed
            self._datasets[key] = out
        return open_dataset(self._datasets[key])

    def session_copy(self, to: Path, recipe: dict[str, object] | None = None, /, **overrides: object) -> Path:
        """A copy of :meth:`session` at ``to``, to change."""
        shutil.copytree(self.session(recipe, **overrides), to, symlinks=True)
        return to

    def dataset_copy(self, to: Path, recipe: dict[str, object] | None = None, /, **overrides: object) -> Path:
        """A copy of :meth:`converted`'s folder at ``to``, to write into (a split, a lock, damage)."""
        shutil.copytree(self.converted(recipe, **overrides).root, to, symlinks=True)
        return to


@pytest.fixture(scope="session")
def synthetic(tmp_path_factory: pytest.TempPathFactory) -> SyntheticSessions:
    return SyntheticSessions(tmp_path_factory.mktemp("synthetic"))


@pytest.fixture
def no_hang():
    """Fail a test that blocks (a FIFO opened for reading without a writer waits for ever)
    instead of hanging the suite: an alarm after 60 s raises in the test. A guard against a
    hang, not a measure of speed (``benchmarks/bench_hostile_inputs.py`` times the refusals)."""
    import signal

    def _raise(signum, frame):  # noqa: ARG001
        raise TimeoutError("blocked for 60 s: the read waited on something that is not a regular file")

    old = signal.signal(signal.SIGALRM, _raise)
    signal.alarm(60)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, old)
