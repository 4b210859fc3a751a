"""The store: a converted dataset folder and the outputs made beside it.

- ``layout``: every output path, file name, metadata key and Arrow schema;
- ``locking``: one writer per folder, shared locks for readers;
- ``integrity``: the manifest reader, file checks and ``verify``;
- ``outputs``: the marker of an output folder (stats report, LeRobot export, run);
- ``run_folder``: the layout of a reference-model run (``run.json``, ``metrics.json``; no torch);
- ``dataset``: the read side (``open_dataset``: pandas and numpy views, ``TakeData``);
- ``checks``: the one validation every reader of a dataset makes, under a shared lock.
"""
