"""Imports every command module so that each registers itself on the app
(:mod:`hands_data.cli.main` imports this; :mod:`hands_data.cli.app` never does)."""

from . import (  # noqa: F401
    convert_cmd,
    export_cmd,
    lerobot_cmd,
    render_cmd,
    report_cmd,
    schemas_cmd,
    split_cmd,
    stats_cmd,
    synth_cmd,
    train_cmd,
    verify_cmd,
)
