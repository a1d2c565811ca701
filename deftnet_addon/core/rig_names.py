"""Bone names as evidence for rig mapping: tokens, body side, role, and the bones to ignore.

A name is split into lower-case tokens (namespaces such as ``mixamorig1:`` or ``Armature|``
dropped, camelCase and ``_ . - space`` separators split, prefixes such as ``DEF-`` or
``CC_Base_`` dropped). The side comes from ``l``/``left``/``r``/``right`` tokens (``.L``,
``_l``, ``l_``, ``Left``, Daz's ``lThigh``), the role from synonyms of each canonical joint
(thigh/upleg/hip, shin/calf/knee/leg, foot/ankle, toe/ball, upperarm/arm, forearm/elbow/
lowerarm, hand/wrist, pelvis/hips, CMU's ``lowerback``/``lowerneck``...). Twist, finger, face,
IK/pole/control and end bones are *extra*: never a canonical joint.
"""
import re
from dataclasses import dataclass
from functools import lru_cache

_NAMESPACE = re.compile(r"[:|]")
_WORDS = re.compile(r"[A-Z]+(?=[A-Z][a-z])|[A-Z]?[a-z]+|[A-Z]+|\d+")
_PREFIX_TOKENS = {"def", "org", "mch", "cc", "base", "bip", "j", "b", "mixamorig", "valvebiped",
                  "rig", "armature", "c"}
_SIDES = {"l": "l", "left": "l", "r": "r", "right": "r"}
_EXTRA_TOKENS = {
    "twist", "roll", "share", "ik", "fk", "pole", "target", "tgt", "ctrl", "control", "mch",
    "helper", "corrective", "null", "nub", "end", "tip", "site", "top", "finger", "thumb",
    "index", "middle", "mid", "ring", "pinky", "little", "metacarpal", "carpal", "eye",
    "jaw", "tongue", "teeth", "tooth", "brow", "lid", "lip", "cheek", "nose", "ear", "mouth",
    "face", "facial", "hair", "breast", "ribs", "weapon", "prop", "attach", "socket", "heel",
    "bigtoe", "smalltoe", "big", "small", "vis", "ponytail", "skirt", "cape", "tail",
    "metatarsals", "metatarsal", "rot", "offset", "upperjaw", "lowerjaw"}
# (role, sided, pattern on the joined role tokens) in priority order: a name with a side token
# takes the first sided role whose pattern matches, a name without one the first centre role
_ROLES = tuple((role, sided, re.compile(pattern)) for role, sided, pattern in (
    ("clavicle", True, r"clavicle|collar"),
    ("elbow", True, r"forearm|lowerarm|loarm|elbow"),
    ("shoulder", True, r"upperarm|uparm|shldr|humerus|arm"),
    ("wrist", True, r"hand|wrist"),
    ("hip", True, r"thigh|upleg|upperleg|femur|^hip$"),
    ("toe", True, r"toe|ball"),
    ("ankle", True, r"foot|ankle"),
    ("knee", True, r"shin|calf|knee|lowerleg|loleg|^leg$"),
    ("neck", False, r"neck"),
    ("head", False, r"^head"),
    ("chest", False, r"chest|thorax|upperback"),
    ("spine", False, r"lowerback|abdomen|waist"),
    ("hips", False, r"pelvis|hips|^hip$"),
))


@dataclass(frozen=True)
class NameInfo:
    """What a bone name says: ``side`` ('l', 'r' or None), ``role`` (a canonical joint name
    without its side, 'clavicle', or None) and whether the bone is ``extra`` (never a joint)."""
    side: object
    role: object
    extra: bool


def name_tokens(name: str) -> list:
    """Lower-case tokens of a bone name without its namespace and rig prefixes."""
    base = _NAMESPACE.split(name)[-1]
    tokens = [w.lower() for w in _WORDS.findall(base)]
    while tokens and tokens[0] in _PREFIX_TOKENS and len(tokens) > 1:
        tokens = tokens[1:]
    return tokens


def _side_and_words(tokens):
    side, words = None, []
    for t in tokens:
        if t in _SIDES:
            side = side or _SIDES[t]
            continue
        for word, s in (("left", "l"), ("right", "r")):
            if t.startswith(word) and len(t) > len(word):
                side, t = side or s, t[len(word):]
        words.append(t)
    return side, words


@lru_cache(maxsize=8192)
def name_info(name: str) -> NameInfo:
    """Side, role and extra flag of one bone name (see the module docstring)."""
    tokens = name_tokens(name)
    side, words = _side_and_words(tokens)
    words = [w for w in words if not w.isdigit()]
    joined = "".join(words)
    role = next((candidate for candidate, sided, pattern in _ROLES
                 if sided == bool(side) and pattern.search(joined)), None)
    # a "twist" neck is the neck itself on some rigs (Reallusion's NeckTwist01)
    extra = (any(w in _EXTRA_TOKENS for w in words) and role != "neck") \
        or name.upper().startswith("MCH-")
    return NameInfo(side, role, extra)
