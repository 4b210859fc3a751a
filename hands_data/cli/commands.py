"""Imports every command module so that each registers itself on the app."""

from . import convert_cmd, export_cmd, report_cmd, schemas_cmd, split_cmd, synth_cmd, train_cmd  # noqa: F401
