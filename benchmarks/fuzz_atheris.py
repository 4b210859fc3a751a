"""Coverage-guided fuzzing of one reader with atheris (libFuzzer), for long runs.

The targets and seeds are the hypothesis harness's (``tests/fuzz/targets.py``); a finding is
any exception other than a ``HandsDataError`` (NumPy floating-point warnings included), or a
crash. See ``docs/fuzzing.md``.

    pip install atheris
    python benchmarks/fuzz_atheris.py bvh -- -max_total_time=600 -rss_limit_mb=4096
    python benchmarks/fuzz_atheris.py --list

Arguments after ``--`` go to libFuzzer (``-runs=N``, ``-max_len=N``, a corpus folder ...).
The seed is written to a corpus folder (``--corpus``, default a temporary one) first.
"""

from __future__ import annotations

import argparse
import shutil
import sys
import tempfile
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))


def main() -> None:
    argv = sys.argv[1:]
    libfuzzer = argv[argv.index("--") + 1:] if "--" in argv else []
    ours = argv[:argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("target", nargs="?")
    ap.add_argument("--list", action="store_true", help="list the targets")
    ap.add_argument("--corpus", type=Path, default=None)
    args = ap.parse_args(ours)

    import atheris

    # the third-party libraries first, so that only hands-data's own code is instrumented
    import defusedxml.ElementTree  # noqa: F401
    import numpy  # noqa: F401
    import pandas  # noqa: F401
    import pydantic  # noqa: F401
    import scipy.io.wavfile  # noqa: F401
    import scipy.signal  # noqa: F401

    with atheris.instrument_imports():
        import hands_data.io.annotations  # noqa: F401
        import hands_data.io.audio  # noqa: F401
        import hands_data.io.bvh  # noqa: F401
        import hands_data.io.fbx  # noqa: F401
        import hands_data.io.transcripts  # noqa: F401
        import hands_data.pipeline.discovery  # noqa: F401
    from tests.fuzz.targets import make_targets, run_target

    work = Path(tempfile.mkdtemp(prefix="fuzz-atheris-"))
    targets = {t.name: t for t in make_targets(work / "seeds")}
    if args.list or args.target is None:
        print("targets:", ", ".join(targets))
        return
    target = targets[args.target]
    corpus = args.corpus or work / "corpus"
    corpus.mkdir(parents=True, exist_ok=True)
    (corpus / "seed").write_bytes(target.seed)
    case = work / "case"
    count = {"n": 0}

    def one(data: bytes) -> None:
        count["n"] += 1
        shutil.rmtree(case, ignore_errors=True)
        case.mkdir()
        run_target(target, data, case)

    atheris.Setup([sys.argv[0], *libfuzzer, str(corpus)], one)
    try:
        atheris.Fuzz()
    finally:
        print(f"{target.name}: {count['n']} inputs", file=sys.stderr)


if __name__ == "__main__":
    main()
