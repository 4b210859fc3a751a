"""The convert pipeline: export folders in, a converted dataset out.

- ``discovery``: an export folder (layout, index file or one file) -> ``TakeSource`` records;
- ``assembly``: the one place that wires the readers into a take (``TakeData``);
- ``handovers``: the derived handover quantities (transfer frames, regions, per-frame phase);
- ``journal``: the journal of a conversion in progress (what a crash leaves to resume from);
- ``conversion``: ``convert`` and ``merge`` (plan, process pool, manifest, tables, card).

``docs/architecture.md`` draws the data path.
"""
