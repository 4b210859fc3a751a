"""The `hands-data` command line (Typer): argument handling and progress display only."""
