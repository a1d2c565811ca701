"""A zoo of procedurally generated humanoid rigs in many naming and structure conventions.

Pure numpy, no bpy: each rig is ``Rig(names, parents, heads, tails, deform, truth)`` with
``truth`` the bone of every canonical joint. Conventions differ in names (prefixes, side
tokens, synonyms), structure (extra spine/neck bones, clavicles, hip-offset bones, a root,
Reallusion's split hip/pelvis, twist bones as leaves or inside the chain), extras (fingers,
face, toe/head ends, heels, IK targets and poles, props, Rigify's ORG/MCH duplicates), the
axes (Z or Y up, any facing), the units and the arm pose (T or A). Used by the mapping tests
and ``benchmark_mapping.py``; bone names follow public knowledge of each rig family.
"""
from dataclasses import dataclass

import numpy as np

# generic body, metres: x = character's left, y = forward, z = up
_LEG = {"hip": (0.10, 0.0, 0.95), "knee": (0.10, 0.015, 0.52), "ankle": (0.10, 0.0, 0.09),
        "toe": (0.10, 0.14, 0.02), "toe_tip": (0.10, 0.21, 0.02)}
_SHOULDER_AT, _ARM = np.array([0.18, -0.01, 1.46]), (0.29, 0.25, 0.09)   # upper, fore, hand


@dataclass
class Rig:
    """One generated rig: bones (parents before children) and the true canonical mapping."""
    name: str
    names: list
    parents: np.ndarray
    heads: np.ndarray
    tails: np.ndarray
    deform: np.ndarray
    truth: dict


class _Bones:
    def __init__(self):
        self.names, self.parents, self.heads, self.tails, self.deform = [], [], [], [], []

    def add(self, name, parent, head, tail, deform=True):
        self.names.append(name)
        self.parents.append(-1 if parent is None else self.names.index(parent))
        self.heads.append(np.asarray(head, float))
        self.tails.append(np.asarray(tail, float))
        self.deform.append(deform)
        return name


def _arm_points(side, a_pose):
    sign = 1.0 if side == "l" else -1.0
    angle = np.radians(45.0 if a_pose else 0.0)
    direction = np.array([sign * np.cos(angle), 0.0, -np.sin(angle)])
    start = _SHOULDER_AT * [sign, 1, 1]
    elbow = start + direction * _ARM[0] + [0, -0.01, 0]
    wrist = elbow + direction * _ARM[1] + [0, 0.01, 0]
    return start, elbow, wrist, wrist + direction * _ARM[2], direction


def _leg_points(side):
    sign = 1.0 if side == "l" else -1.0
    return {k: np.array(v) * [sign, 1, 1] for k, v in _LEG.items()}


def _chain(b, names, parent, points, twist, twist_name, deform=True):
    """Bones ``names`` along ``points``; twist: 'leaf' children or 'chain' segments."""
    out = []
    for k, name in enumerate(names):
        head, tail = points[k], points[k + 1]
        if twist == "chain" and k < 2:
            mid = (head + tail) / 2
            b.add(name, parent, head, mid, deform)
            parent = b.add(twist_name(name), name, mid, tail, deform)
            out.append(name)
            continue
        parent = b.add(name, parent, head, tail, deform)
        out.append(name)
        if twist == "leaf" and k < 2:
            b.add(twist_name(name), name, head + (tail - head) * 0.5, tail, deform)
    return out


def _fingers(b, hand, wrist_tip, direction, fmt):
    for f, finger in enumerate(("thumb", "index", "middle", "ring", "pinky")):
        parent = hand
        base = wrist_tip + np.array([0.0, 0.04 - 0.02 * f, 0.0])
        for k in range(3):
            head = base + direction * 0.03 * k
            parent = b.add(fmt(finger.capitalize(), k + 1), parent, head,
                           head + direction * 0.028)


def build(spec):
    """A :class:`Rig` from a convention ``spec`` (see :data:`CONVENTIONS`)."""
    n = spec["names"]
    side_fmt = lambda key, s: n[key].format(s=spec["sides"][s], c=s.upper())
    b = _Bones()
    truth = {}
    top = None
    if spec.get("root"):
        top = b.add(spec["root"], None, (0, 0, 0), (0, 0.2, 0))
    if spec.get("split_pelvis"):          # Reallusion: hip -> pelvis (legs) and hip -> waist
        top = b.add(n["hip_root"], top, (0, 0, 1.0), (0, 0, 1.06))
        hips = b.add(n["hips"], top, (0, 0, 1.0), (0, 0, 0.94))
        spine_parent = top
    else:
        hips = b.add(n["hips"], top, (0, 0, 1.0), (0, 0, 1.06))
        spine_parent = hips
    truth["hips"] = hips
    spine_names = n["spine"]
    zs = np.linspace(1.06 if not spec.get("split_pelvis") else 1.0, 1.35, len(spine_names) + 1)
    parent = spine_parent
    for k, name in enumerate(spine_names):
        parent = b.add(name, parent, (0, 0, zs[k]), (0, 0, zs[k + 1]))
    truth["spine"] = spine_names[0]
    chest = b.add(n["chest"], parent, (0, 0, 1.35), (0, 0, 1.49))
    truth["chest"] = chest
    neck_z = np.linspace(1.49, 1.62, len(n["neck"]) + 1)
    parent = chest
    for k, name in enumerate(n["neck"]):
        parent = b.add(name, parent, (0, 0, neck_z[k]), (0, 0, neck_z[k + 1]))
    truth["neck"] = n["neck"][0]
    head = b.add(n["head"], parent, (0, 0, 1.62), (0, 0.01, 1.8))
    truth["head"] = head
    if spec.get("face"):
        b.add(n.get("eye", "{s}_eye").format(s="L"), head, (0.03, 0.08, 1.7), (0.03, 0.1, 1.7))
        b.add(n.get("eye", "{s}_eye").format(s="R"), head, (-0.03, 0.08, 1.7), (-0.03, 0.1, 1.7))
        b.add(n.get("jaw", "jaw"), head, (0, 0.02, 1.65), (0, 0.09, 1.6))
    if spec.get("head_end"):
        b.add(n["head_end"], head, (0, 0.01, 1.8), (0, 0.01, 1.9))
    for s in ("l", "r"):
        _limbs(b, spec, side_fmt, s, hips, chest, truth)
    if spec.get("ik"):
        _controls(b, spec, top or hips)
    if spec.get("org"):
        _org_copies(b)
    return Rig(spec["id"], b.names, np.array(b.parents), np.array(b.heads), np.array(b.tails),
               np.array(b.deform), truth)


def _limbs(b, spec, side_fmt, s, hips, chest, truth):
    n = spec["names"]
    twist = spec.get("twist")
    fmt = spec.get("twist_fmt", "{}_twist")
    def twist_name(name):
        if isinstance(fmt, str):
            return fmt.format(name)
        return name.replace(*fmt) if fmt[0] in name else name + fmt[1]
    start, elbow, wrist, tip, direction = _arm_points(s, spec.get("a_pose", False))
    clav = b.add(side_fmt("clavicle", s), chest, start * [0.15, 1, 1] + [0, 0, -0.02],
                 start - direction * 0.01)
    arm = _chain(b, [side_fmt(k, s) for k in ("upper_arm", "forearm", "hand")], clav,
                 [start, elbow, wrist, tip], twist, twist_name)
    truth.update({f"shoulder_{s}": arm[0], f"elbow_{s}": arm[1], f"wrist_{s}": arm[2]})
    if spec.get("fingers"):
        _fingers(b, arm[2], tip, direction, lambda f, k: side_fmt("finger", s).format(
            f=f, k=k) if "finger" in n else f"{f}{k}_{s}")
    leg = _leg_points(s)
    parent = hips
    if spec.get("hip_offset"):           # CMU: a bone from the pelvis centre to the hip joint
        parent = b.add(side_fmt("hip_offset", s), hips, (0, 0, 1.0), leg["hip"])
    if spec.get("pelvis_side"):          # Blender metarig: pelvis.L beside the thigh
        b.add(side_fmt("pelvis_side", s), hips, (0, 0, 1.0),
              leg["hip"] * [1.4, 1, 1.1] + [0, 0.1, 0])
    pts = [leg[k] for k in ("hip", "knee", "ankle", "toe", "toe_tip")]
    chain = _chain(b, [side_fmt(k, s) for k in ("thigh", "shin", "foot", "toe")], parent, pts,
                   twist, twist_name)
    truth.update({f"hip_{s}": chain[0], f"knee_{s}": chain[1], f"ankle_{s}": chain[2],
                  f"toe_{s}": chain[3]})
    if spec.get("heel"):
        b.add(side_fmt("heel", s), chain[2], leg["ankle"] + [0, -0.02, -0.06],
              leg["ankle"] + [0, -0.07, -0.07])
    if spec.get("toe_end"):
        b.add(side_fmt("toe_end", s), chain[3], leg["toe_tip"], leg["toe_tip"] + [0, 0.04, 0])


def _controls(b, spec, root):
    """IK targets at the feet and hands, knee/elbow poles out in front (non-deforming)."""
    for s, sign in (("L", 1), ("R", -1)):
        fmt = spec.get("ik_fmt", "ik_{part}_{s}")
        b.add(fmt.format(part="foot", s=s), root, (0.1 * sign, 0, 0.09), (0.1 * sign, 0.1, 0.09),
              False)
        b.add(fmt.format(part="knee_pole", s=s), root, (0.1 * sign, 0.6, 0.52),
              (0.1 * sign, 0.65, 0.52), False)
        b.add(fmt.format(part="hand", s=s), root, (0.6 * sign, 0.1, 1.1), (0.6 * sign, 0.2, 1.1),
              False)


def _org_copies(b):
    """Rigify's ORG- and MCH- copies of every DEF- bone, with the same hierarchy."""
    for prefix in ("ORG-", "MCH-"):
        for k in [i for i, name in enumerate(b.names) if name.startswith("DEF-")]:
            parent = b.parents[k]
            pname = None if parent < 0 else (prefix + b.names[parent][4:]
                                             if b.names[parent].startswith("DEF-")
                                             else b.names[parent])
            b.add(prefix + b.names[k][4:], pname, b.heads[k], b.tails[k], False)


def _names(hips, spine, chest, neck, head, clavicle, upper_arm, forearm, hand, thigh, shin,
           foot, toe, **more):
    return dict(hips=hips, spine=spine, chest=chest, neck=neck, head=head, clavicle=clavicle,
                upper_arm=upper_arm, forearm=forearm, hand=hand, thigh=thigh, shin=shin,
                foot=foot, toe=toe, **more)


CONVENTIONS = (
    dict(id="mixamo", sides={"l": "Left", "r": "Right"}, fingers=True, face=True,
         toe_end=True, head_end=True, names=_names(
             "mixamorig:Hips", ["mixamorig:Spine", "mixamorig:Spine1"], "mixamorig:Spine2",
             ["mixamorig:Neck"], "mixamorig:Head", "mixamorig:{s}Shoulder", "mixamorig:{s}Arm",
             "mixamorig:{s}ForeArm", "mixamorig:{s}Hand", "mixamorig:{s}UpLeg", "mixamorig:{s}Leg",
             "mixamorig:{s}Foot", "mixamorig:{s}ToeBase", toe_end="mixamorig:{s}Toe_End",
             head_end="mixamorig:HeadTop_End", eye="mixamorig:{s}Eye",
             finger="mixamorig:{s}Hand{{f}}{{k}}")),
    dict(id="mixamo1_apose_yup", sides={"l": "Left", "r": "Right"}, a_pose=True, fingers=True,
         axes="y_up", units=100.0, names=_names(
             "mixamorig1:Hips", ["mixamorig1:Spine", "mixamorig1:Spine1"], "mixamorig1:Spine2",
             ["mixamorig1:Neck"], "mixamorig1:Head", "mixamorig1:{s}Shoulder",
             "mixamorig1:{s}Arm", "mixamorig1:{s}ForeArm", "mixamorig1:{s}Hand",
             "mixamorig1:{s}UpLeg", "mixamorig1:{s}Leg", "mixamorig1:{s}Foot",
             "mixamorig1:{s}ToeBase")),
    dict(id="rigify_def", sides={"l": "L", "r": "R"}, twist="chain", twist_fmt="{}.001",
         org=True, ik=True, ik_fmt="MCH-{part}_ik.{s}", heel=False, face=True, names=_names(
             "DEF-spine", ["DEF-spine.001", "DEF-spine.002"], "DEF-spine.003",
             ["DEF-spine.004", "DEF-spine.005"], "DEF-spine.006", "DEF-shoulder.{s}",
             "DEF-upper_arm.{s}", "DEF-forearm.{s}", "DEF-hand.{s}", "DEF-thigh.{s}",
             "DEF-shin.{s}", "DEF-foot.{s}", "DEF-toe.{s}", eye="DEF-eye.{s}", jaw="DEF-jaw")),
    dict(id="blender_metarig", sides={"l": "L", "r": "R"}, heel=True, pelvis_side=True,
         a_pose=True, names=_names(
             "spine", ["spine.001", "spine.002"], "spine.003", ["spine.004", "spine.005"],
             "spine.006", "shoulder.{s}", "upper_arm.{s}", "forearm.{s}", "hand.{s}",
             "thigh.{s}", "shin.{s}", "foot.{s}", "toe.{s}", heel="heel.02.{s}",
             pelvis_side="pelvis.{s}")),
    dict(id="unreal_ue4", sides={"l": "l", "r": "r"}, root="root", twist="leaf",
         twist_fmt="{}_twist_01", ik=True, fingers=True, axes="z_up_x_forward", units=100.0,
         names=_names("pelvis", ["spine_01", "spine_02"], "spine_03", ["neck_01"], "head",
                      "clavicle_{s}", "upperarm_{s}", "lowerarm_{s}", "hand_{s}", "thigh_{s}",
                      "calf_{s}", "foot_{s}", "ball_{s}", finger="{{f}}_0{{k}}_{s}")),
    dict(id="unreal_ue5", sides={"l": "l", "r": "r"}, root="root", twist="leaf",
         twist_fmt="{}_twist_01", fingers=True, names=_names(
             "pelvis", ["spine_01", "spine_02", "spine_03", "spine_04"], "spine_05",
             ["neck_01", "neck_02"], "head", "clavicle_{s}", "upperarm_{s}", "lowerarm_{s}",
             "hand_{s}", "thigh_{s}", "calf_{s}", "foot_{s}", "ball_{s}")),
    dict(id="reallusion_cc3", sides={"l": "L", "r": "R"}, split_pelvis=True, twist="leaf",
         twist_fmt="{}Twist01", fingers=True, face=True, axes="y_up", units=100.0,
         names=_names("CC_Base_Pelvis", ["CC_Base_Waist", "CC_Base_Spine01"],
                      "CC_Base_Spine02", ["CC_Base_NeckTwist01", "CC_Base_NeckTwist02"],
                      "CC_Base_Head", "CC_Base_{s}_Clavicle", "CC_Base_{s}_Upperarm",
                      "CC_Base_{s}_Forearm", "CC_Base_{s}_Hand", "CC_Base_{s}_Thigh",
                      "CC_Base_{s}_Calf", "CC_Base_{s}_Foot", "CC_Base_{s}_ToeBase",
                      hip_root="CC_Base_Hip", eye="CC_Base_{s}_Eye", jaw="CC_Base_JawRoot",
                      finger="CC_Base_{s}_{{f}}{{k}}")),
    dict(id="reallusion_cc4_namespaced", sides={"l": "L", "r": "R"}, split_pelvis=True,
         root="RL_BoneRoot", twist="leaf", twist_fmt="{}Twist01", names=_names(
             "Armature|CC_Base_Pelvis", ["Armature|CC_Base_Waist", "Armature|CC_Base_Spine01"],
             "Armature|CC_Base_Spine02", ["Armature|CC_Base_NeckTwist01"],
             "Armature|CC_Base_Head", "Armature|CC_Base_{s}_Clavicle",
             "Armature|CC_Base_{s}_Upperarm", "Armature|CC_Base_{s}_Forearm",
             "Armature|CC_Base_{s}_Hand", "Armature|CC_Base_{s}_Thigh",
             "Armature|CC_Base_{s}_Calf", "Armature|CC_Base_{s}_Foot",
             "Armature|CC_Base_{s}_ToeBase", hip_root="Armature|CC_Base_Hip")),
    dict(id="daz_genesis8", sides={"l": "l", "r": "r"}, split_pelvis=True, twist="chain",
         twist_fmt=("Bend", "Twist"), a_pose=True, fingers=True, axes="y_up", units=100.0,
         names=_names("pelvis", ["abdomenLower", "abdomenUpper", "chestLower"], "chestUpper",
                      ["neckLower", "neckUpper"], "head", "{s}Collar", "{s}ShldrBend",
                      "{s}ForearmBend", "{s}Hand", "{s}ThighBend", "{s}Shin", "{s}Foot",
                      "{s}Toe", hip_root="hip", finger="{s}{{f}}{{k}}")),
    dict(id="vrm_vroid", sides={"l": "L", "r": "R"}, a_pose=True, root="Root", fingers=True,
         face=True, axes="y_up_z_back", names=_names(
             "J_Bip_C_Hips", ["J_Bip_C_Spine", "J_Bip_C_Chest"], "J_Bip_C_UpperChest",
             ["J_Bip_C_Neck"],
             "J_Bip_C_Head", "J_Bip_{s}_Shoulder", "J_Bip_{s}_UpperArm", "J_Bip_{s}_LowerArm",
             "J_Bip_{s}_Hand", "J_Bip_{s}_UpperLeg", "J_Bip_{s}_LowerLeg", "J_Bip_{s}_Foot",
             "J_Bip_{s}_ToeBase", eye="J_Adj_{s}_FaceEye", jaw="J_Bip_C_Jaw",
             finger="J_Bip_{s}_{{f}}{{k}}")),
    dict(id="makehuman_default", sides={"l": "L", "r": "R"}, twist="chain",
         twist_fmt=("01.", "02."), names=_names(
             "root", ["spine05", "spine04", "spine03", "spine02"], "spine01", ["neck01", "neck02"],
             "head", "clavicle.{s}", "upperarm01.{s}", "lowerarm01.{s}", "wrist.{s}",
             "upperleg01.{s}", "lowerleg01.{s}", "foot.{s}", "toe1-1.{s}")),
    dict(id="cmu_cmuconvert", sides={"l": "Left", "r": "Right"}, hip_offset=True,
         axes="y_up", units=100.0 / 2.54, names=_names(
             "Hips", ["LowerBack", "Spine"], "Spine1", ["Neck", "Neck1"], "Head",
             "{s}Shoulder", "{s}Arm", "{s}ForeArm", "{s}Hand", "{s}UpLeg", "{s}Leg", "{s}Foot",
             "{s}ToeBase", hip_offset="{c}HipJoint")),
    dict(id="cmu_original", sides={"l": "Left", "r": "Right"}, hip_offset=True, axes="y_up",
         units=100.0, names=_names(
             "Hips", ["lowerback", "Chest"], "Chest2", ["lowerneck", "Neck"], "Head",
             "{s}Collar", "{s}Shoulder", "{s}Elbow", "{s}Wrist", "{s}Hip", "{s}Knee",
             "{s}Ankle", "{s}Toe", hip_offset="{c}HipJoint")),
    dict(id="bandai_namco", sides={"l": "L", "r": "R"}, root="joint_Root", axes="y_up",
         units=100.0, names=_names(
             "Hips", ["Spine"], "Chest", ["Neck"], "Head", "Shoulder_{s}", "UpperArm_{s}",
             "LowerArm_{s}", "Hand_{s}", "UpperLeg_{s}", "LowerLeg_{s}", "Foot_{s}",
             "Toes_{s}")),
    dict(id="human36m", sides={"l": "Left", "r": "Right"}, toe_end=True, head_end=True,
         axes="y_up", units=1000.0, names=_names(
             "Hips", ["Spine"], "Spine1", ["Neck"], "Head", "{s}Shoulder", "{s}Arm",
             "{s}ForeArm", "{s}Hand", "{s}UpLeg", "{s}Leg", "{s}Foot", "{s}ToeBase",
             toe_end="{s}ToeEnd", head_end="HeadEnd")),
    dict(id="smpl", sides={"l": "L", "r": "R"}, axes="y_up", names=_names(
        "Pelvis", ["Spine1", "Spine2"], "Spine3", ["Neck"], "Head", "{s}_Collar",
        "{s}_Shoulder", "{s}_Elbow", "{s}_Wrist", "{s}_Hip", "{s}_Knee", "{s}_Ankle",
        "{s}_Foot")),
    dict(id="daz_genesis9", sides={"l": "l", "r": "r"}, split_pelvis=True, twist="leaf",
         twist_fmt="{}_twist1", a_pose=True, axes="y_up", units=100.0, names=_names(
             "pelvis", ["spine1", "spine2", "spine3"], "spine4", ["neck1", "neck2"], "head",
             "{s}_shoulder", "{s}_upperarm", "{s}_forearm", "{s}_hand", "{s}_thigh",
             "{s}_shin", "{s}_foot", "{s}_toes", hip_root="hip")),
    dict(id="game_tilted", sides={"l": "L", "r": "R"}, root="Root", ik=True, fingers=True,
         face=True, axes="tilted", units=1.0, names=_names(
             "b_Hips", ["b_Spine"], "b_Chest", ["b_Neck"], "b_Head", "b_Clavicle_{s}",
             "b_UpperArm_{s}", "b_LowerArm_{s}", "b_Hand_{s}", "b_Thigh_{s}", "b_Calf_{s}",
             "b_Foot_{s}", "b_Toe_{s}", eye="b_Eye_{s}", jaw="b_Jaw")),
)

# (up, forward, left) of each axes convention, in the rig's armature space
_AXES = {
    None: ((0, 0, 1), (0, -1, 0)),                 # Blender: Z up, facing -Y
    "y_up": ((0, 1, 0), (0, 0, 1)),               # BVH / Maya: Y up, facing +Z
    "y_up_z_back": ((0, 1, 0), (0, 0, -1)),
    "z_up_x_forward": ((0, 0, 1), (1, 0, 0)),     # Unreal: facing +X
}


def _frame(axes):
    if axes == "tilted":
        up = np.array([0.3, 0.2, 0.93])
        up /= np.linalg.norm(up)
        fwd = np.cross(up, [1.0, 0.0, 0.0])
        fwd /= np.linalg.norm(fwd)
    else:
        up, fwd = (np.array(v, float) for v in _AXES[axes])
    left = np.cross(up, fwd)
    return np.stack((left, fwd, up), axis=1)       # columns: where body x, y, z go


def zoo_rig(spec):
    """The rig of one convention, in its own axes and units."""
    rig = build(spec)
    m = _frame(spec.get("axes")) * float(spec.get("units", 1.0))
    rig.heads = rig.heads @ m.T
    rig.tails = rig.tails @ m.T
    return rig


def anonymised(rig, seed=0):
    """The same rig with bones renamed ``bone_000``... in a shuffled (parents-first) order."""
    rng = np.random.default_rng(seed)
    order, placed = [], set()
    remaining = list(range(len(rig.names)))
    rng.shuffle(remaining)
    while remaining:
        for k in list(remaining):
            if rig.parents[k] < 0 or rig.parents[k] in placed:
                order.append(k)
                placed.add(k)
                remaining.remove(k)
    new_index = {old: i for i, old in enumerate(order)}
    names = [f"bone_{i:03d}" for i in range(len(order))]
    rename = {rig.names[old]: names[i] for i, old in enumerate(order)}
    return Rig(rig.name + "_anonymous", names,
               np.array([new_index[rig.parents[o]] if rig.parents[o] >= 0 else -1
                         for o in order]),
               rig.heads[order], rig.tails[order], rig.deform[order],
               {j: rename[b] for j, b in rig.truth.items()})


def big_rig(bones=200):
    """A Mixamo-style rig padded with finger-like extra bones to ``bones`` bones."""
    rig = zoo_rig(CONVENTIONS[0])
    names, parents = list(rig.names), list(rig.parents)
    heads, tails = list(rig.heads), list(rig.tails)
    hand = names.index("mixamorig:LeftHand")
    while len(names) < bones:
        k = len(names)
        parents.append(hand if k % 4 == 0 else k - 1)
        heads.append(tails[parents[-1]])
        tails.append(heads[-1] + np.array([0.004, 0.0, -0.003]))
        names.append(f"extra_{k:03d}")
    return Rig("big", names, np.array(parents), np.array(heads), np.array(tails),
               np.ones(len(names), bool), rig.truth)


def quadruped(tail=True):
    """A four-legged rig (Z up, facing -Y): hind legs from the pelvis, front legs and the
    neck from the chest, optionally a tail."""
    b = _Bones()
    b.add("pelvis", None, (0, 0.5, 0.8), (0, 0.3, 0.82))
    parent = "pelvis"
    for k, y in enumerate((0.3, 0.0, -0.3)):
        parent = b.add(f"spine{k}", parent, (0, y, 0.82), (0, y - 0.3, 0.84))
    b.add("chest", parent, (0, -0.6, 0.84), (0, -0.7, 0.86))
    b.add("neck", "chest", (0, -0.7, 0.86), (0, -0.9, 1.05))
    b.add("head", "neck", (0, -0.9, 1.05), (0, -1.1, 1.0))
    for side, x in (("L", 0.15), ("R", -0.15)):
        for top, y0 in (("pelvis", 0.5), ("chest", -0.6)):
            tag = "hind" if top == "pelvis" else "front"
            parent = top
            pts = [(x, y0, 0.75), (x, y0 + 0.05, 0.45), (x, y0 - 0.02, 0.15), (x, y0, 0.03),
                   (x, y0 - 0.08, 0.0), (x, y0 - 0.12, 0.0)]
            for k in range(5):
                parent = b.add(f"{tag}_leg{k}.{side}", parent, pts[k], pts[k + 1])
    if tail:
        parent = "pelvis"
        for k in range(4):
            parent = b.add(f"tail{k}", parent, (0, 0.5 + 0.15 * k, 0.8 - 0.05 * k),
                           (0, 0.65 + 0.15 * k, 0.75 - 0.05 * k))
    return Rig("quadruped", b.names, np.array(b.parents), np.array(b.heads), np.array(b.tails),
               np.array(b.deform), {})


def single_chain(bones=12):
    """A rope/tentacle: one chain of ``bones`` bones."""
    b = _Bones()
    parent = None
    for k in range(bones):
        parent = b.add(f"chain_{k:02d}", parent, (0, 0, 0.1 * k), (0, 0, 0.1 * (k + 1)))
    return Rig("single_chain", b.names, np.array(b.parents), np.array(b.heads),
               np.array(b.tails), np.array(b.deform), {})
