"""The canonical skeleton the models use, and exact bone-name profiles of common rigs.

Each canonical joint is the *head* of one bone of the source rig. Rig profiles list the
bone names per joint; :func:`map_bones` picks the profile that explains the most joints
(case-insensitive, ignoring namespace prefixes such as ``mixamorig:``) and applies a
user override on top. It serves skeletons with fixed names (Human3.6M) and checks; any
other rig is mapped from its structure by :mod:`.rig_mapping`.
"""
import re
from collections.abc import Sequence

from .errors import DeftNetError

CANONICAL_JOINTS = (
    "hips", "spine", "chest", "neck", "head",
    "shoulder_l", "elbow_l", "wrist_l",
    "shoulder_r", "elbow_r", "wrist_r",
    "hip_l", "knee_l", "ankle_l", "toe_l",
    "hip_r", "knee_r", "ankle_r", "toe_r",
)
CANONICAL_PARENTS = (
    -1, 0, 1, 2, 3,
    2, 5, 6,
    2, 8, 9,
    0, 11, 12, 13,
    0, 15, 16, 17,
)
LEFT_RIGHT_SWAP = tuple(CANONICAL_JOINTS.index(
    n.replace("_l", "_x").replace("_r", "_l").replace("_x", "_r")) for n in CANONICAL_JOINTS)


def _side(table, left, right):
    out = {}
    for joint, names in table.items():
        out[joint + "_l"] = tuple(n.format(s=left) for n in names)
        out[joint + "_r"] = tuple(n.format(s=right) for n in names)
    return out


def _profile(centre, limbs, left, right):
    profile = {k: tuple(v) if isinstance(v, (tuple, list)) else (v,) for k, v in centre.items()}
    profile.update(_side(limbs, left, right))
    return profile


RIG_PROFILES = {
    # CMU ASF->BVH conversions, Mixamo (after the namespace is stripped), Human3.6M
    "cmu_bvh": _profile(
        {"hips": "Hips", "spine": ("LowerBack", "Spine"), "chest": ("Spine1", "Spine2"),
         "neck": "Neck", "head": "Head"},
        {"shoulder": ("{s}Arm",), "elbow": ("{s}ForeArm",), "wrist": ("{s}Hand",),
         "hip": ("{s}UpLeg",), "knee": ("{s}Leg",), "ankle": ("{s}Foot",),
         "toe": ("{s}ToeBase", "{s}Toe_End")}, "Left", "Right"),
    "mixamo": _profile(
        {"hips": "Hips", "spine": "Spine", "chest": ("Spine2", "Spine1"), "neck": "Neck",
         "head": "Head"},
        {"shoulder": ("{s}Arm",), "elbow": ("{s}ForeArm",), "wrist": ("{s}Hand",),
         "hip": ("{s}UpLeg",), "knee": ("{s}Leg",), "ankle": ("{s}Foot",),
         "toe": ("{s}ToeBase",)}, "Left", "Right"),
    "human36m": _profile(
        {"hips": "Hips", "spine": "Spine", "chest": "Spine1", "neck": "Neck", "head": "Head"},
        {"shoulder": ("{s}Arm",), "elbow": ("{s}ForeArm",), "wrist": ("{s}Hand",),
         "hip": ("{s}UpLeg",), "knee": ("{s}Leg",), "ankle": ("{s}Foot",),
         "toe": ("{s}ToeBase",)}, "Left", "Right"),
    "reallusion_cc": _profile(
        {"hips": ("CC_Base_Pelvis", "CC_Base_Hip"), "spine": "CC_Base_Waist",
         "chest": ("CC_Base_Spine02", "CC_Base_Spine01"),
         "neck": ("CC_Base_NeckTwist01", "CC_Base_NeckTwist02"), "head": "CC_Base_Head"},
        {"shoulder": ("CC_Base_{s}_Upperarm",), "elbow": ("CC_Base_{s}_Forearm",),
         "wrist": ("CC_Base_{s}_Hand",), "hip": ("CC_Base_{s}_Thigh",),
         "knee": ("CC_Base_{s}_Calf",), "ankle": ("CC_Base_{s}_Foot",),
         "toe": ("CC_Base_{s}_ToeBase",)}, "L", "R"),
    "bandai_namco": _profile(
        {"hips": "Hips", "spine": "Spine", "chest": "Chest", "neck": "Neck", "head": "Head"},
        {"shoulder": ("UpperArm_{s}",), "elbow": ("LowerArm_{s}",), "wrist": ("Hand_{s}",),
         "hip": ("UpperLeg_{s}",), "knee": ("LowerLeg_{s}",), "ankle": ("Foot_{s}",),
         "toe": ("Toes_{s}",)}, "L", "R"),
    "rigify": _profile(
        {"hips": "DEF-spine", "spine": "DEF-spine.001", "chest": ("DEF-spine.003", "DEF-spine.002"),
         "neck": "DEF-spine.004", "head": "DEF-spine.006"},
        {"shoulder": ("DEF-upper_arm.{s}",), "elbow": ("DEF-forearm.{s}",),
         "wrist": ("DEF-hand.{s}",), "hip": ("DEF-thigh.{s}",), "knee": ("DEF-shin.{s}",),
         "ankle": ("DEF-foot.{s}",), "toe": ("DEF-toe.{s}",)}, "L", "R"),
    "blender_metarig": _profile(
        {"hips": "spine", "spine": "spine.001", "chest": ("spine.003", "spine.002"),
         "neck": "spine.004", "head": ("spine.006", "spine.005")},
        {"shoulder": ("upper_arm.{s}",), "elbow": ("forearm.{s}",), "wrist": ("hand.{s}",),
         "hip": ("thigh.{s}",), "knee": ("shin.{s}",), "ankle": ("foot.{s}",),
         "toe": ("toe.{s}",)}, "L", "R"),
    "unreal_mannequin": _profile(
        {"hips": "pelvis", "spine": "spine_01", "chest": ("spine_03", "spine_02"),
         "neck": "neck_01", "head": "head"},
        {"shoulder": ("upperarm_{s}",), "elbow": ("lowerarm_{s}",), "wrist": ("hand_{s}",),
         "hip": ("thigh_{s}",), "knee": ("calf_{s}",), "ankle": ("foot_{s}",),
         "toe": ("ball_{s}",)}, "l", "r"),
}


class MappingError(DeftNetError, ValueError):
    """A rig whose bones cannot be mapped to the canonical joints."""


def normalise_name(name: str) -> str:
    """Bone name without namespace prefixes (``mixamorig:``, ``Armature|``), lower case."""
    return re.split(r"[:|]", name)[-1].lower()


def _match(profile, lookup):
    found = {}
    for joint, candidates in profile.items():
        for cand in candidates:
            hit = lookup.get(cand.lower())
            if hit is not None:
                found[joint] = hit
                break
    return found


def map_bones(bone_names: Sequence[str], override: dict[str, str] | None = None,
              joints: Sequence[str] = CANONICAL_JOINTS) -> tuple[str, dict[str, str]]:
    """Map canonical ``joints`` to bone names of a rig.

    Returns ``(profile_name, {joint: bone_name})`` for the best profile, with ``override``
    ({joint: bone_name}) applied on top. Raises :class:`MappingError` naming the missing
    joints when any of ``joints`` stays unmapped, or when an override names an unknown bone.
    """
    lookup = {}
    for name in bone_names:
        lookup.setdefault(normalise_name(name), name)
    best_name, best = None, {}
    for profile_name, profile in RIG_PROFILES.items():
        found = _match({j: profile[j] for j in joints}, lookup)
        if len(found) > len(best):
            best_name, best = profile_name, found
    for joint, bone in (override or {}).items():
        if joint not in CANONICAL_JOINTS:
            raise MappingError(f"unknown canonical joint {joint!r} in override")
        if bone not in bone_names:
            raise MappingError(f"override bone {bone!r} for {joint} is not in the rig")
        best[joint] = bone
    missing = [j for j in joints if j not in best]
    if missing:
        raise MappingError("rig cannot be mapped, missing joints: " + ", ".join(missing))
    return best_name or "override", {j: best[j] for j in joints}
