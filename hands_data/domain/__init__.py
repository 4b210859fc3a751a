"""The data model of 3HANDS, shared by every part of the package.

- ``conventions``: units, axes, time base, roles, the clap protocol;
- ``clock``: the audio <-> motion clock map; ``intervals``: span merging;
- ``records``: the pydantic records (Skeleton, Take, Handover, SyncInfo, the manifest, the
  activity catalogue);
- ``motion``: ``Motion``, one actor's animation; ``skeleton_profile``: the Captury-69 profile;
- ``takedata``: ``TakeData``, a take's typed records and arrays, which every exporter reads.
"""
