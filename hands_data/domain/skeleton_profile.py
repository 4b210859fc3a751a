"""The Captury-69 skeleton profile: joint names, hierarchy, free axes, limits, roles.

Reconstructed from The Captury's default avatar (``Root > Hips > Spine … Spine4 > Neck > Head >
HeadEE``, ``*HandEE``, ``*FootEE``), the finger naming its Unity plugin expects
(``{Left,Right}Hand{Thumb,Index,Middle,Ring,Pinky}{1,2,3}``) and 3HANDS' published counts:
27 body joints + 21 per hand (Hand, 15 phalanges, 5 tips) = 69 joints, 107 degrees of freedom.
The free axes and limits are a biomechanical reconstruction, not Captury's internal model;
``docs/skeleton.md`` says where each number comes from.

Rest offsets are for a 1.75 m person in a T-pose facing +Z, Y up, arms along +-X, in metres.
The generated JSON lives in ``schemas/captury69.json`` (and inside the package).
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence

from hands_data.domain.records import JointProfile, Skeleton, SkeletonProfile

__all__ = ["CAPTURY69", "captury69_profile", "match_profile", "ProfileMatch", "hand_joints"]

_FINGERS = ("Thumb", "Index", "Middle", "Ring", "Pinky")


def _lim(*axes: tuple[str, float, float]) -> tuple[list[str], list[tuple[float, float]]]:
    return [a for a, _, _ in axes], [(lo, hi) for _, lo, hi in axes]


def _body(side: str) -> list[tuple[str, str, tuple[float, float, float], tuple]]:
    s = 1.0 if side == "Left" else -1.0
    return [
        (f"{side}Shoulder", "Spine4", (s * 0.035, 0.045, 0.0), _lim(("Z", -15, 30), ("Y", -20, 20))),
        (f"{side}Arm", f"{side}Shoulder", (s * 0.145, 0.0, 0.0),
         _lim(("Z", -90, 135), ("Y", -100, 100), ("X", -90, 90))),
        (f"{side}ForeArm", f"{side}Arm", (s * 0.28, 0.0, 0.0), _lim(("Y", -150, 150), ("X", -90, 90))),
        (f"{side}Hand", f"{side}ForeArm", (s * 0.255, 0.0, 0.0), _lim(("Z", -70, 80), ("Y", -30, 30))),
        (f"{side}HandEE", f"{side}Hand", (s * 0.19, 0.0, 0.0), _lim()),
    ]


def _leg(side: str) -> list[tuple[str, str, tuple[float, float, float], tuple]]:
    s = 1.0 if side == "Left" else -1.0
    return [
        (f"{side}UpLeg", "Hips", (s * 0.09, -0.065, 0.0), _lim(("X", -120, 30), ("Z", -45, 45), ("Y", -45, 45))),
        (f"{side}Leg", f"{side}UpLeg", (0.0, -0.43, 0.0), _lim(("X", 0, 150))),
        (f"{side}Foot", f"{side}Leg", (0.0, -0.42, 0.0), _lim(("X", -45, 30), ("Z", -30, 30))),
        (f"{side}ToeBase", f"{side}Foot", (0.0, -0.07, 0.13), _lim(("X", -30, 60))),
        (f"{side}FootEE", f"{side}ToeBase", (0.0, 0.0, 0.06), _lim()),
    ]


def _hand(side: str) -> list[tuple[str, str, tuple[float, float, float], tuple]]:
    s = 1.0 if side == "Left" else -1.0
    hand = f"{side}Hand"
    out = []
    # base of each finger relative to the wrist: (along the arm, sideways towards thumb (+Z is front))
    bases = {"Thumb": (0.025, -0.015, 0.035), "Index": (0.09, 0.0, 0.025),
             "Middle": (0.095, 0.0, 0.005), "Ring": (0.09, 0.0, -0.015), "Pinky": (0.08, -0.005, -0.035)}
    lengths = {"Thumb": (0.04, 0.032, 0.027), "Index": (0.045, 0.026, 0.022),
               "Middle": (0.05, 0.03, 0.024), "Ring": (0.047, 0.028, 0.023),
               "Pinky": (0.037, 0.021, 0.02)}
    for finger in _FINGERS:
        bx, by, bz = bases[finger]
        l1, l2, l3 = lengths[finger]
        if finger == "Thumb":
            axes1 = _lim(("Z", -30, 60), ("Y", -40, 40), ("X", -30, 30))
            axes2 = _lim(("Y", -10, 60), ("Z", -20, 20))
        elif finger in ("Ring", "Pinky"):
            axes1 = _lim(("Z", -20, 90), ("Y", -20, 20), ("X", -15, 15))
            axes2 = _lim(("Z", 0, 110))
        else:
            axes1 = _lim(("Z", -20, 90), ("Y", -20, 20))
            axes2 = _lim(("Z", 0, 110))
        axes3 = _lim(("Z", 0, 80))
        n = f"{hand}{finger}"
        out.append((f"{n}1", hand, (s * bx, by, bz), axes1))
        out.append((f"{n}2", f"{n}1", (s * l1, 0.0, 0.0), axes2))
        out.append((f"{n}3", f"{n}2", (s * l2, 0.0, 0.0), axes3))
        out.append((f"{n}EE", f"{n}3", (s * l3, 0.0, 0.0), _lim()))
    return out


def captury69_profile() -> SkeletonProfile:
    """Build the Captury-69 profile (69 joints, 107 DoF) in Captury's BVH storage order."""
    spec: list[tuple[str, str | None, tuple[float, float, float], tuple]] = [
        ("Hips", None, (0.0, 0.985, 0.0), _lim(("X", -180, 180), ("Y", -180, 180), ("Z", -180, 180))),
    ]
    spine_parent = "Hips"
    for name, dy in (("Spine", 0.08), ("Spine1", 0.07), ("Spine2", 0.07), ("Spine3", 0.07), ("Spine4", 0.07)):
        spec.append((name, spine_parent, (0.0, dy, 0.0), _lim(("X", -30, 30), ("Y", -25, 25), ("Z", -20, 20))))
        spine_parent = name
    spec.append(("Neck", "Spine4", (0.0, 0.09, 0.0), _lim(("X", -40, 40), ("Y", -50, 50), ("Z", -30, 30))))
    spec.append(("Head", "Neck", (0.0, 0.1, 0.01), _lim(("X", -40, 40), ("Y", -60, 60), ("Z", -30, 30))))
    spec.append(("HeadEE", "Head", (0.0, 0.16, 0.0), _lim()))
    for side in ("Left", "Right"):
        body = _body(side)
        spec += body[:4]  # Shoulder, Arm, ForeArm, Hand
        spec += _hand(side)
        spec.append(body[4])  # HandEE beside the fingers
    for side in ("Left", "Right"):
        spec += _leg(side)

    joints = []
    for name, parent, offset, (axes, limits) in spec:
        if name.startswith("Left"):
            # The limits above are written for the right side. The left side is its mirror
            # image in x (M R M, M = diag(-1, 1, 1)): angles about Y and Z change sign.
            limits = [(-hi, -lo) if a in ("Y", "Z") else (lo, hi) for a, (lo, hi) in zip(axes, limits, strict=True)]
        joints.append(
            JointProfile(
                name=name,
                parent=parent,
                rest_offset=offset,
                translation_dof=3 if parent is None else 0,
                rotation_axes=axes,
                rotation_limits_deg=limits,
            )
        )
    roles = {
        "pelvis": ["Hips"],
        "chest_notch": ["Neck"],
        "face": ["Head", "HeadEE"],
        "head": ["Head"],
        "left_wrist": ["LeftHand"],
        "right_wrist": ["RightHand"],
        "left_palm": ["LeftHand", "LeftHandIndex1", "LeftHandPinky1"],
        "right_palm": ["RightHand", "RightHandIndex1", "RightHandPinky1"],
        "left_fingertips": [f"LeftHand{f}EE" for f in _FINGERS],
        "right_fingertips": [f"RightHand{f}EE" for f in _FINGERS],
        "left_shoulder": ["LeftArm"],
        "right_shoulder": ["RightArm"],
    }
    return SkeletonProfile(
        name="captury69",
        description=(
            "The Captury body + hands skeleton as exported in 3HANDS: 27 body joints and 21 per "
            "hand (Hand, 15 phalanges, 5 tips); free rotation axes and limits reconstructed."
        ),
        joints=joints,
        roles=roles,
        rest_pose="T-pose facing +Z, Y up, arms along +-X, 1.75 m tall",
    )


CAPTURY69 = captury69_profile()


class ProfileMatch:
    """How a skeleton's joint names compare with a profile's (reported, never hidden)."""

    def __init__(self, profile: SkeletonProfile, joint_names: Sequence[str]) -> None:
        expected = [j.name for j in profile.joints]
        have = set(joint_names)
        self.profile = profile.name
        self.missing = [n for n in expected if n not in have]
        self.extra = [n for n in joint_names if n not in set(expected)]
        self.order_matches = list(joint_names) == expected

    @property
    def matches(self) -> bool:
        return not self.missing and not self.extra

    def summary(self) -> str:
        if self.matches:
            return f"matches {self.profile}" + ("" if self.order_matches else " (different order)")

        def listed(names: list[str]) -> str:  # " (the first five names…)", or nothing without names
            return " (" + ", ".join(names[:5]) + ("…" if len(names) > 5 else "") + ")" if names else ""

        return (
            f"differs from {self.profile}: {len(self.missing)} missing"
            f"{listed(self.missing)}, "
            f"{len(self.extra)} extra"
            f"{listed(self.extra)}"
        )


def match_profile(joint_names: Sequence[str], profile: SkeletonProfile = CAPTURY69) -> ProfileMatch:
    """Compare joint names with a profile; see :class:`ProfileMatch`."""
    return ProfileMatch(profile, joint_names)


def _descendants(parents: Sequence[int], roots: Iterable[int]) -> set[int]:
    """``roots`` and every joint below them (any storage order)."""
    children: dict[int, list[int]] = {}
    for j, p in enumerate(parents):
        children.setdefault(p, []).append(j)
    out, todo = set(), list(roots)
    while todo:
        j = todo.pop()
        if j not in out:
            out.add(j)
            todo += children.get(j, [])
    return out


def hand_joints(skeleton: Skeleton, profile: SkeletonProfile | None = None) -> set[int]:
    """Indices of the hand joints: the wrists of the profile's wrist roles and all below them.

    Joints are found by exact name from the profile's roles (``left_wrist``, ``right_wrist``;
    default Captury-69), never by substring; a skeleton without those names has no hand joints.
    """
    roles = (profile or CAPTURY69).roles
    names = skeleton.joint_names
    wrists = [names.index(n) for r in ("left_wrist", "right_wrist") for n in roles[r] if n in names]
    return _descendants([j.parent for j in skeleton.joints], wrists)
