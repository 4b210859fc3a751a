"""Imports every command module so that each registers itself on the app."""

from . import convert_cmd, export_cmd, report_cmd, schemas_cmd, split_cmd, stats_cmd, synth_cmd  # noqa: F401
