"""Conventions: the single source of truth for units, axes, time and rotation layouts.

`docs/conventions.md` explains each constant; code never hard-codes these values elsewhere.
"""

from __future__ import annotations

from typing import Final, Literal, get_args

#: Version of the on-disk layout of a converted dataset (``dataset.json``'s ``schema_version``).
#: A reader reads every minor version of its major. 1.1: one flat ``frames/`` folder (1.0 had
#: ``frames/pair=<pair>/``), ``source_root`` relative to the dataset folder (1.0: absolute),
#: a failed take's ``remedy``. 1.2: a skeleton's id hashes its whole record (unit, up axis,
#: channels, root convention and profile match too; 1.1 hashed names, parents, offsets and end
#: sites), so takes share a skeleton file only when it would be byte for byte the same; older
#: ids are read as they are.
SCHEMA_VERSION: Final = "1.2"

#: Output length unit: every position and offset hands-data writes is in metres.
OUTPUT_UNIT: Final = "m"
#: A length unit of a source file.
LengthUnit = Literal["m", "cm", "mm"]
#: A reader's ``unit`` option: a unit, or ``"auto"`` (what the file says, else its default).
SourceUnit = LengthUnit | Literal["auto"]
UNIT_TO_METRES: Final[dict[str, float]] = {"m": 1.0, "cm": 0.01, "mm": 0.001}

#: Axes of every output: right-handed, Y up (as BVH).
UP_AXIS: Final = "Y"
HANDEDNESS: Final = "right"

#: Time base: integer nanoseconds; frame f of a take is at ``f * frame_period_ns``.
NS_PER_S: Final = 1_000_000_000
#: Captury's capture rate in 3HANDS.
CAPTURY_FPS: Final = 25
CAPTURY_FRAME_PERIOD_NS: Final = NS_PER_S // CAPTURY_FPS

#: The clap protocol: three claps at the start and three at the end of every take; the sync
#: searches this many seconds at each end of the audio for them (widened around the motion's
#: clap triplets, see ``hands_data.sync.clap_windows``).
CLAP_WINDOW_S: Final = 15.0

#: Quaternions are unit quaternions stored as (x, y, z, w).
QUATERNION_LAYOUT: Final = "xyzw"
#: The 6D rotation representation: first two columns of the rotation matrix, concatenated
#: as (r00, r10, r20, r01, r11, r21); decoded with Gram-Schmidt.
ROT6D_LAYOUT: Final = "columns"

#: BVH channel orders are intrinsic: ``Zrotation Xrotation Yrotation`` means R = Rz @ Rx @ Ry.
BVH_EULER_INTRINSIC: Final = True

#: Root convention: a root with position channels takes its world position from the channels
#: and its OFFSET is ignored (bvhio, PyMO and bvhtoolbox agree).
RootConvention = Literal["channels", "channels+offset"]
DEFAULT_ROOT_CONVENTION: Final[RootConvention] = "channels"

#: Actor roles in a 3HANDS take: the primary does the activity, the robot participant enacts
#: the hip-mounted third arm.
Role = Literal["primary", "robot"]
ROLES: Final[tuple[Role, ...]] = get_args(Role)
#: An actor's role as recorded: a single file of unnamed roles gives ``"unknown"``.
ActorRole = Literal["primary", "robot", "unknown"]
#: A body side (palms, wrists).
Side = Literal["left", "right"]

#: The learning tasks of a handover: the robot's trajectory (the SVAE), the region of transfer
#: (the ROT CVAE) and the handover timing (the classifier). A split makes windows for each, the
#: reference models train one model each, a run folder holds one checkpoint each; this order
#: everywhere.
Task = Literal["trajectory", "rot", "timing"]
TASKS: Final[tuple[Task, ...]] = get_args(Task)


def seconds_to_ns(seconds: float) -> int:
    """Round a duration in seconds to integer nanoseconds."""
    return round(seconds * NS_PER_S)


def frame_period_ns_from_seconds(frame_time_s: float) -> int:
    """Integer frame period from a float frame time, snapping to an integer rate when close.

    BVH writes ``Frame Time: 0.0333333`` for 30 Hz; the nearest integer rate is taken when the
    given time is within 1e-4 relative of it, so that ``t_ns`` does not drift over long takes.
    """
    if not frame_time_s > 0:
        raise ValueError(f"frame time must be positive, got {frame_time_s!r}")
    rate = 1.0 / frame_time_s
    nearest = round(rate)
    if nearest > 0 and abs(rate - nearest) <= 1e-4 * nearest:
        return round(NS_PER_S / nearest)
    return round(frame_time_s * NS_PER_S)
