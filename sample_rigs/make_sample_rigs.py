"""Regenerate ``sample_rigs/``: small humanoid armatures with irregular walks and a dance step.

    python sample_rigs/make_sample_rigs.py [--output-dir sample_rigs]
    blender --background --python sample_rigs/make_sample_rigs.py -- [--output-dir sample_rigs]

Each file holds one armature (Z-up, metres, facing and walking towards -Y) with one action,
built procedurally: a right/left gait phase per frame from a list of known heel-strike frames
with deliberately irregular cycle lengths; foot targets planted during stance and following a
swing arc whose height still falls at landing (a sharp heel strike); the pelvis moving forward
with a little bob and sway; analytic two-bone IK for thigh and shin; feet kept flat (or
pitched onto the toe, or pivoting, in the dance); arms swinging. Keys are written through
the add-on's ``anim_io.write_action`` from a ``Motion``.

The rigs use different bone-naming conventions and rotation modes, so the name mapping and
every rotation I/O path are exercised:

=====================  ==================  ====  ========================================
file                   naming              fps   rotation modes
=====================  ==================  ====  ========================================
metarig_walk.blend     Blender metarig     24    quaternion everywhere
mixamo_walk.blend      Mixamo              30    Euler XYZ, legs YZX, one bone axis-angle
unreal_walk.blend      Unreal mannequin    30    quaternion, spine YXZ, legs ZYX; root bone
dance_step.blend       Bandai-Namco        30    quaternion, right foot XZY, toes axis-angle
=====================  ==================  ====  ========================================

Run it with the oldest supported Blender (the 4.2 wheel: ``/work/venvs/bl42``): a file saved
by 4.2 opens in every later version (its actions are converted to slotted ones on load),
while 4.4+ write slotted actions (and 5.0+ a new file header) that 4.2 cannot read; so the
script refuses newer versions unless ``--any-version`` is given.

The source actions carry **no** contact markers, so contact detection is what finds them;
the known right-foot heel-strike frames are written to ``sample_rigs/contacts.json``
(``{file: {"armature", "action", "fps", "frame_range", "contacts": [...]}}``).
"""
import argparse
import json
import os
import sys

sys.path.insert(0, os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "scripts"))
import _bpy_env  # noqa: E402
import _package  # noqa: E402

bpy = _bpy_env.start_bpy()
import numpy as np  # noqa: E402

PKG, _WHERE = _package.deftnet(prefer_installed=False)
anim_io = _package.submodule(PKG, "blender.anim_io")
quat = _package.submodule(PKG, "core.quaternions")
motion_mod = _package.submodule(PKG, "core.motion")

# --------------------------------------------------------------------------------------
# skeleton: generic joints -> (parent, head, tail, connected); right side is -X
# --------------------------------------------------------------------------------------
SKELETON = (
    ("hips", None, (0, 0, 0.92), (0, 0, 1.02), False),
    ("spine", "hips", (0, 0, 1.02), (0, 0, 1.14), True),
    ("spine1", "spine", (0, 0, 1.14), (0, 0, 1.26), True),
    ("chest", "spine1", (0, 0, 1.26), (0, 0, 1.42), True),
    ("neck", "chest", (0, 0, 1.42), (0, 0, 1.52), True),
    ("head", "neck", (0, 0, 1.52), (0, -0.02, 1.72), True),
)
LIMBS = (
    ("clavicle", "chest", (0.02, 0, 1.40), (0.17, 0, 1.40), False),
    ("upper_arm", "clavicle", (0.18, 0, 1.40), (0.20, 0.0, 1.12), False),
    ("forearm", "upper_arm", (0.20, 0.0, 1.12), (0.21, -0.02, 0.86), True),
    ("hand", "forearm", (0.21, -0.02, 0.86), (0.21, -0.03, 0.78), True),
    ("thigh", "hips", (0.10, 0, 0.92), (0.10, 0, 0.50), False),
    ("shin", "thigh", (0.10, 0, 0.50), (0.10, 0, 0.08), True),
    ("foot", "shin", (0.10, 0, 0.08), (0.10, -0.13, 0.02), True),
    ("toe", "foot", (0.10, -0.13, 0.02), (0.10, -0.20, 0.02), True),
)

NAMING = {
    "metarig": dict(
        hips="spine", spine="spine.001", spine1="spine.002", chest="spine.003",
        neck="spine.004", head="spine.005", clavicle="shoulder.{S}", upper_arm="upper_arm.{S}",
        forearm="forearm.{S}", hand="hand.{S}", thigh="thigh.{S}", shin="shin.{S}",
        foot="foot.{S}", toe="toe.{S}", L="L", R="R"),
    "mixamo": dict(
        hips="mixamorig:Hips", spine="mixamorig:Spine", spine1="mixamorig:Spine1",
        chest="mixamorig:Spine2", neck="mixamorig:Neck", head="mixamorig:Head",
        clavicle="mixamorig:{S}Shoulder", upper_arm="mixamorig:{S}Arm",
        forearm="mixamorig:{S}ForeArm", hand="mixamorig:{S}Hand", thigh="mixamorig:{S}UpLeg",
        shin="mixamorig:{S}Leg", foot="mixamorig:{S}Foot", toe="mixamorig:{S}ToeBase",
        L="Left", R="Right"),
    "unreal": dict(
        root="root", hips="pelvis", spine="spine_01", spine1="spine_02", chest="spine_03",
        neck="neck_01", head="head", clavicle="clavicle_{S}", upper_arm="upperarm_{S}",
        forearm="lowerarm_{S}", hand="hand_{S}", thigh="thigh_{S}", shin="calf_{S}",
        foot="foot_{S}", toe="ball_{S}", L="l", R="r"),
    "bandai": dict(
        hips="Hips", spine="Spine", spine1="Spine1", chest="Chest", neck="Neck", head="Head",
        clavicle="Shoulder_{S}", upper_arm="UpperArm_{S}", forearm="LowerArm_{S}",
        hand="Hand_{S}", thigh="UpperLeg_{S}", shin="LowerLeg_{S}", foot="Foot_{S}",
        toe="Toes_{S}", L="L", R="R"),
}


def joint_table(scale=1.0, root=False, extra=0):
    """[(joint, parent, head, tail, connected)] for the generic humanoid (right side -X).

    root: add a ground-level root bone above the hips (Unreal style); extra: add that many
    small finger-like bones under the hands (for benchmarks that want more bones).
    """
    s = float(scale)
    table = []
    if root:
        table.append(("root", None, (0, 0, 0), (0, -0.2, 0), False))
    for name, parent, head, tail, conn in SKELETON:
        table.append((name, "root" if root and parent is None else parent, head, tail, conn))
    for side, sign in (("L", 1.0), ("R", -1.0)):
        for name, parent, head, tail, conn in LIMBS:
            mirror = lambda p: (sign * p[0], p[1], p[2])
            par = parent if parent in ("chest", "hips") else f"{parent}_{side}"
            table.append((f"{name}_{side}", par, mirror(head), mirror(tail), conn))
    for i in range(extra):
        side, sign = ("L", 1.0) if i % 2 == 0 else ("R", -1.0)
        k = i // 2
        parent = f"hand_{side}" if k % 3 == 0 else table[-2][0]
        x, y = sign * (0.20 + 0.005 * (k % 3)), -0.03 - 0.01 * (k // 3 % 5)
        z = 0.78 - 0.02 * (k % 3)
        table.append((f"extra_{side}_{k:02d}", parent, (x, y, z), (x, y, z - 0.02), False))
    return [(n, p, tuple(s * np.array(h, float)), tuple(s * np.array(t, float)), c)
            for n, p, h, t, c in table]


def bone_name(naming, joint):
    """Rig bone name of generic ``joint`` (``thigh_R`` -> ``thigh.R`` etc.)."""
    table = NAMING[naming]
    base, _, side = joint.rpartition("_")
    if side in ("L", "R") and base in table:
        return table[base].format(S=table[side])
    if joint in table:
        return table[joint]
    return joint.replace("_L", "." + table["L"]).replace("_R", "." + table["R"]) \
        if naming == "metarig" else joint


def build_armature(name, naming, scale=1.0, root=False, extra=0):
    """Create armature object ``name``; returns ``(obj, {joint: bone name})``."""
    table = joint_table(scale, root, extra)
    names = {j: bone_name(naming, j) for j, *_ in table}
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    bpy.context.scene.collection.objects.link(obj)
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj
    bpy.ops.object.mode_set(mode='EDIT')
    for joint, parent, head, tail, conn in table:
        eb = arm.edit_bones.new(names[joint])
        eb.head, eb.tail, eb.roll = head, tail, 0.0
        if parent is not None:
            eb.parent = arm.edit_bones[names[parent]]
            eb.use_connect = conn
    bpy.ops.object.mode_set(mode='OBJECT')
    return obj, names


# --------------------------------------------------------------------------------------
# gait
# --------------------------------------------------------------------------------------
def axis_rot(axis, a):
    """(..., 3, 3) rotations by angles ``a`` (radians) about axis "x", "y" or "z"."""
    return quat.to_matrix(quat.from_axis_angle(np.eye(3)["xyz".index(axis)], a))


def extend(strikes, frames):
    """Heel strikes padded with extrapolated cycles so they cover all ``frames``."""
    s = [float(x) for x in strikes]
    while s[0] > frames[0] - 1:
        s.insert(0, s[0] - (s[1] - s[0]))
    while s[-1] < frames[-1] + 1:
        s.append(s[-1] + (s[-1] - s[-2]))
    return np.array(s)


def phase(frames, strikes):
    """Continuous gait phase: k + fraction of cycle k, with cycle k = [strike k, strike k+1)."""
    s = extend(strikes, frames)
    k = np.clip(np.searchsorted(s, frames, side="right") - 1, 0, len(s) - 2)
    return k + (frames - s[k]) / (s[k + 1] - s[k]), s, k


def foot_track(frames, strikes, plants, yaw_land, yaw_off, pitch, ankle_off, stance=0.6,
               lift=0.10):
    """Ankle targets (F, 3) and foot rotations (F, 3, 3) of one foot.

    strikes: heel-strike frames (padded internally); plants (K, 3): ball (toe joint) position
    on the floor of each stance k, one per padded cycle; yaw_land/yaw_off (K,): foot yaw at
    landing and at toe-off (a pivot when they differ); pitch (K,): heel raise during stance
    (a toe-only step when > 0); ankle_off: rest vector ball -> ankle. Stance is the first
    ``stance`` fraction of each cycle; the swing arc's height is lift*sin(pi*s), so it still
    falls at landing (sharp strike).
    """
    ph, s, k = phase(frames, strikes)
    u = ph - k
    swing = u >= stance
    sw = np.where(swing, (u - stance) / (1 - stance), 0.0)
    nxt = np.minimum(k + 1, len(plants) - 1)
    ease = 0.5 * (1 - np.cos(np.pi * sw))
    # stance: yaw turns from land to off about the ankle (heel pivot); swing: towards next
    st = np.clip(u / stance, 0, 1)
    yaw = np.where(swing, yaw_off[k] + (yaw_land[nxt] - yaw_off[k]) * ease,
                   yaw_land[k] + (yaw_off[k] - yaw_land[k]) * (0.5 - 0.5 * np.cos(np.pi * st)))
    pit = np.where(swing, pitch[k] + (pitch[nxt] - pitch[k]) * ease, pitch[k])
    rot = axis_rot("z", yaw) @ axis_rot("x", pit)
    # the ankle during stance: above the planted ball (landing yaw), fixed even while pivoting
    land_rot = axis_rot("z", yaw_land) @ axis_rot("x", pitch)
    ankle_plant = plants + np.einsum("kij,j->ki", land_rot, ankle_off)
    ankle = np.where(swing[:, None],
                     ankle_plant[k] + (ankle_plant[nxt] - ankle_plant[k]) * ease[:, None],
                     ankle_plant[k])
    ankle[:, 2] += np.where(swing, lift * np.sin(np.pi * sw), 0.0)
    return ankle, rot


def two_bone_ik(hip, ankle, l1, l2, pole):
    """Knee positions (F, 3) for hip->knee->ankle with bone lengths l1, l2, bending to ``pole``."""
    d_vec = ankle - hip
    d = np.linalg.norm(d_vec, axis=1)
    reach = l1 + l2
    if np.any(d > reach * 0.9999):
        raise ValueError(f"foot target out of reach by {np.max(d - reach) * 1000:.1f} mm")
    u = d_vec / d[:, None]
    n = pole[None, :] - np.sum(pole[None, :] * u, axis=1)[:, None] * u
    n /= np.linalg.norm(n, axis=1)[:, None]
    cos_a = np.clip((l1 ** 2 + d ** 2 - l2 ** 2) / (2 * l1 * d), -1, 1)
    sin_a = np.sqrt(1 - cos_a ** 2)
    return hip + l1 * (cos_a[:, None] * u + sin_a[:, None] * n)


def aim(rest_dir, new_dir, lateral=(1.0, 0.0, 0.0)):
    """Global delta rotations (F, 3, 3) turning a bone along ``rest_dir`` to ``new_dir`` with
    its bend axis kept as close as possible to ``lateral``."""
    def frame(d):
        d = d / np.linalg.norm(d, axis=-1, keepdims=True)
        x = np.broadcast_to(np.asarray(lateral, float), d.shape)
        x = x - np.sum(x * d, axis=-1, keepdims=True) * d
        x = x / np.linalg.norm(x, axis=-1, keepdims=True)
        return np.stack((x, d, np.cross(x, d)), axis=-1)
    return frame(new_dir) @ np.swapaxes(frame(np.asarray(rest_dir, float)), -1, -2)


def _smooth(x, sigma):
    if sigma <= 0:
        return x
    r = int(3 * sigma)
    w = np.exp(-0.5 * (np.arange(-r, r + 1) / sigma) ** 2)
    w /= w.sum()
    xp = np.pad(x, ((r, r),) + ((0, 0),) * (x.ndim - 1), mode="edge")
    return np.stack([np.convolve(xp[:, i], w, mode="valid") for i in range(x.shape[1])], 1)


class Pose:
    """Desired armature-space pose of every bone: global delta rotations and root heads."""

    def __init__(self, obj, names, num_frames):
        self.obj, self.names = obj, names
        bones = obj.data.bones
        self.rest = {j: np.array(bones[n].matrix_local) for j, n in names.items()}
        self.length = {j: bones[n].length for j, n in names.items()}
        eye = np.broadcast_to(np.eye(3), (num_frames, 3, 3))
        self.delta = {j: eye.copy() for j in names}
        self.heads = {}
        self.f = num_frames

    def head_rest(self, j):
        return self.rest[j][:3, 3]

    def to_motion(self, fps, frame_start):
        """Local channels (a Motion) reproducing the desired pose through Blender's FK."""
        bones = self.obj.data.bones
        order = [b.name for b in anim_io._ordered_bones(self.obj)]
        joint_of = {n: j for j, n in self.names.items()}
        index = {n: i for i, n in enumerate(order)}
        parents = np.array([index[bones[n].parent.name] if bones[n].parent else -1 for n in order])
        rest = np.array([np.array(bones[n].matrix_local) for n in order])
        f, nb = self.f, len(order)
        pose = np.zeros((f, nb, 4, 4))
        basis = np.zeros((f, nb, 4, 4))
        for i, n in enumerate(order):
            j = joint_of[n]
            p = parents[i]
            pose[:, i, :3, :3] = self.delta[j] @ rest[i, :3, :3]
            pose[:, i, 3, 3] = 1.0
            if p < 0:
                pose[:, i, :3, 3] = self.heads.get(j, np.broadcast_to(rest[i, :3, 3], (f, 3)))
                basis[:, i] = np.linalg.inv(rest[i]) @ pose[:, i]
            else:
                rel = np.linalg.inv(rest[p]) @ rest[i]
                if j in self.heads:
                    pose[:, i, :3, 3] = self.heads[j]
                else:
                    pose[:, i, :3, 3] = (pose[:, p] @ rel)[:, :3, 3]
                basis[:, i] = np.linalg.inv(rel) @ np.linalg.inv(pose[:, p]) @ pose[:, i]
        rotations = quat.make_continuous(quat.from_matrix(basis[..., :3, :3]), axis=0)
        locations = basis[..., :3, 3].copy()
        locations[np.abs(locations) < 1e-9] = 0.0
        motion = motion_mod.Motion(
            fps=fps, bone_names=order, parents=parents, rest=rest,
            lengths=np.array([bones[n].length for n in order]), rotations=rotations,
            locations=locations, scales=np.ones((f, nb, 3)), frame_start=float(frame_start),
            connected=np.array([bones[n].use_connect for n in order]))
        return motion, pose[..., :3, 3]


def solve_legs(pose, ankles, foot_rots, hip_z):
    """Pelvis height so both feet are reachable, then thigh/shin IK and foot/toe rotations."""
    pose_hips = pose.heads["hips"]
    for side in ("L", "R"):
        # hip joint follows the pelvis' rotation
        off = pose.head_rest(f"thigh_{side}") - pose.head_rest("hips")
        l1, l2 = pose.length[f"thigh_{side}"], pose.length[f"shin_{side}"]
        hip_h = np.einsum("fij,j->fi", pose.delta["hips"], off)
        horiz = np.linalg.norm((pose_hips + hip_h - ankles[side])[:, :2], axis=1)
        max_z = ankles[side][:, 2] + np.sqrt(np.maximum((0.985 * (l1 + l2)) ** 2 - horiz ** 2, 0))
        hip_z = np.minimum(hip_z, max_z - hip_h[:, 2])
    pose.heads["hips"][:, 2] = np.minimum(_smooth(hip_z[:, None], 1.0)[:, 0], hip_z)
    for side in ("L", "R"):
        off = pose.head_rest(f"thigh_{side}") - pose.head_rest("hips")
        hip = pose.heads["hips"] + np.einsum("fij,j->fi", pose.delta["hips"], off)
        l1, l2 = pose.length[f"thigh_{side}"], pose.length[f"shin_{side}"]
        forward = np.array([0.0, -1.0, 0.0])
        knee = two_bone_ik(hip, ankles[side], l1, l2, forward)
        rest_dir = pose.rest[f"thigh_{side}"][:3, 1]
        pose.delta[f"thigh_{side}"] = aim(rest_dir, knee - hip)
        pose.delta[f"shin_{side}"] = aim(pose.rest[f"shin_{side}"][:3, 1], ankles[side] - knee)
        pose.delta[f"foot_{side}"] = foot_rots[side]
        pose.delta[f"toe_{side}"] = axis_rot("z", np.arctan2(foot_rots[side][:, 1, 0],
                                                     foot_rots[side][:, 0, 0]))


def upper_body(pose, ph_r, swing=0.35, twist=0.06):
    """Pelvis yaw/roll, counter-rotating spine, swinging arms, steady head."""
    w = 2 * np.pi * ph_r
    pose.delta["hips"] = axis_rot("z", twist * np.sin(w)) @ axis_rot("y", 0.03 * np.sin(w + 0.5 * np.pi))
    pose.delta["spine"] = pose.delta["hips"] @ axis_rot("z", -0.5 * twist * np.sin(w))
    pose.delta["spine1"] = pose.delta["spine"] @ axis_rot("z", -0.3 * twist * np.sin(w))
    pose.delta["chest"] = axis_rot("z", -0.4 * twist * np.sin(w)) @ axis_rot("x", -0.05)
    pose.delta["neck"] = axis_rot("z", 0.2 * twist * np.sin(w)) @ axis_rot("x", 0.03)
    pose.delta["head"] = pose.delta["neck"] @ axis_rot("x", 0.02 * np.sin(2 * w))
    for side, sign in (("L", -1.0), ("R", 1.0)):
        arm = sign * swing * np.cos(w)          # right arm back when the right heel strikes
        pose.delta[f"clavicle_{side}"] = pose.delta["chest"]
        pose.delta[f"upper_arm_{side}"] = pose.delta["chest"] @ axis_rot("x", arm) @ axis_rot("y", -sign * 0.08)
        bend = -0.25 - 0.15 * np.clip(-arm / swing, 0, 1)
        pose.delta[f"forearm_{side}"] = pose.delta[f"upper_arm_{side}"] @ axis_rot("x", bend)
        pose.delta[f"hand_{side}"] = pose.delta[f"forearm_{side}"] @ axis_rot("x", -0.1)
    for j in pose.delta:
        if j.startswith("extra_"):
            parent_hand = "hand_L" if "_L_" in j else "hand_R"
            pose.delta[j] = pose.delta[parent_hand] @ axis_rot("x", 0.3 + 0.1 * np.sin(w))


def walk(pose, frames, strikes_r, stride, lift=0.1, hip_height=None, sway=0.025):
    """Fill ``pose`` with a walk towards -Y whose right heel strikes at ``strikes_r``."""
    f = len(frames)
    s_r = extend(strikes_r, frames)
    strikes_l = 0.5 * (s_r[:-1] + s_r[1:])          # left heel strikes halfway
    ph_r, _, _ = phase(frames, s_r)
    ball_off = {}
    for side in ("L", "R"):
        ball_off[side] = pose.head_rest(f"foot_{side}") - pose.head_rest(f"toe_{side}")
    x = {side: pose.head_rest(f"toe_{side}")[0] for side in ("L", "R")}
    toe_z = pose.head_rest("toe_R")[2]
    # stride lengths vary a little with the cycle length (irregular walk)
    cyc = np.diff(s_r)
    strides = stride * (0.9 + 0.2 * (cyc - cyc.min()) / max(np.ptp(cyc), 1e-9))
    y_r = -np.concatenate(([0.0], np.cumsum(strides)))          # right plants, per cycle
    y_r -= y_r[np.searchsorted(s_r, frames[0])]                    # near the origin at start
    y_l = 0.5 * (y_r[:-1] + y_r[1:])
    ankles, rots = {}, {}
    for side, strikes, ys in (("R", s_r, y_r), ("L", strikes_l, y_l)):
        k = len(strikes)
        plants = np.stack([np.full(k, x[side]), ys[:k], np.full(k, toe_z)], 1)
        zeros = np.zeros(k)
        ankles[side], rots[side] = foot_track(frames, strikes, plants, zeros, zeros, zeros,
                                              ball_off[side], lift=lift)
    # pelvis: through the midpoint of the feet at every heel strike, steady in between
    knots_t = np.sort(np.concatenate((s_r, strikes_l)))
    mid = lambda t: 0.5 * (np.interp(t, frames, ankles["L"][:, 1]) +
                           np.interp(t, frames, ankles["R"][:, 1]))
    knots_t = knots_t[(knots_t >= frames[0]) & (knots_t <= frames[-1])]
    knots_y = mid(knots_t)
    hips = np.zeros((f, 3))
    hips[:, 1] = np.interp(frames, knots_t, knots_y)
    slope = (knots_y[-1] - knots_y[0]) / (knots_t[-1] - knots_t[0])
    before, after = frames < knots_t[0], frames > knots_t[-1]
    hips[before, 1] = knots_y[0] + slope * (frames[before] - knots_t[0])
    hips[after, 1] = knots_y[-1] + slope * (frames[after] - knots_t[-1])
    hips[:, 1] = _smooth(hips[:, 1:2], 1.5)[:, 0]
    hips[:, 0] = -sway * np.cos(2 * np.pi * (ph_r - 0.3))       # over the stance foot
    rest_z = pose.head_rest("hips")[2]
    base = (hip_height or 0.9) * rest_z
    hip_z = base + 0.012 * rest_z * np.cos(4 * np.pi * (ph_r - 0.25))
    pose.heads["hips"] = hips
    upper_body(pose, ph_r)
    solve_legs(pose, ankles, rots, hip_z)
    return ankles


def dance(pose, frames, strikes_r):
    """A dance step on a planted left foot: the right foot steps forward and pivots on its heel,
    steps to the side onto its toe (heel raised), steps back; repeated."""
    s_r = extend(strikes_r, frames)
    ph_r, _, _ = phase(frames, s_r)
    k = len(s_r)
    first = np.searchsorted(s_r, strikes_r[0])
    xr = pose.head_rest("toe_R")[0]
    xl = pose.head_rest("toe_L")[0]
    toe_z = pose.head_rest("toe_R")[2]
    pattern = [  # (x offset, y, yaw at landing, yaw at toe-off, heel raise)
        (0.0, -0.30, 0.0, -0.7, 0.0),      # forward, then pivot on the heel by 40 degrees
        (-0.22, -0.12, -0.7, -0.7, 0.45),  # side, toe only
        (0.02, 0.22, 0.0, 0.0, 0.0),       # back
    ]
    rows = [pattern[(i - first) % 3] for i in range(k)]
    plants = np.array([(xr + r[0], r[1], toe_z) for r in rows])
    yaw_land = np.array([r[2] for r in rows])
    yaw_off = np.array([r[3] for r in rows])
    pitch = np.array([r[4] for r in rows])
    off_r = pose.head_rest("foot_R") - pose.head_rest("toe_R")
    ankle_r, rot_r = foot_track(frames, s_r, plants, yaw_land, yaw_off, pitch, off_r,
                                stance=0.55, lift=0.12)
    # left foot planted the whole time
    off_l = pose.head_rest("foot_L") - pose.head_rest("toe_L")
    ball_l = np.array([xl, -0.08, toe_z])
    ankle_l = np.broadcast_to(ball_l + off_l, ankle_r.shape).copy()
    rot_l = np.broadcast_to(np.eye(3), rot_r.shape).copy()
    # pelvis: over the left foot while the right swings, between the feet in right stance
    u = ph_r - np.floor(ph_r)
    weight_r = np.where(u < 0.55, 0.5, 0.15)
    hips = np.zeros((len(frames), 3))
    hips[:, :2] = weight_r[:, None] * ankle_r[:, :2] + (1 - weight_r[:, None]) * ankle_l[:, :2]
    hips[:, 1] += 0.03
    hips = _smooth(hips, 3.0)
    rest_z = pose.head_rest("hips")[2]
    hip_z = 0.9 * rest_z + 0.015 * rest_z * np.cos(2 * np.pi * u)
    pose.heads["hips"] = hips
    upper_body(pose, ph_r, swing=0.5, twist=0.12)
    pose.delta["hips"] = pose.delta["hips"] @ axis_rot("z", 0.15 * np.sin(2 * np.pi * ph_r))
    solve_legs(pose, {"L": ankle_l, "R": ankle_r}, {"L": rot_l, "R": rot_r}, hip_z)
    return {"L": ankle_l, "R": ankle_r}


def strikes_from(first, lengths):
    """Heel-strike frames: ``first`` then cumulative cycle ``lengths``."""
    return [int(first)] + [int(first + x) for x in np.cumsum(lengths)]


# rig name, naming, fps, scale, root bone, rotation modes, motion, first strike, cycle lengths
RIGS = (
    dict(file="metarig_walk.blend", armature="MetarigWalker", naming="metarig", fps=24,
         scale=1.0, root=False, action="walk_irregular", kind="walk", first=9,
         lengths=(28, 31, 26, 30, 27, 32), tail=11, stride=0.92),
    dict(file="mixamo_walk.blend", armature="MixamoWalker", naming="mixamo", fps=30,
         scale=0.95, root=False, action="mixamo.com|walk", kind="walk", first=7,
         lengths=(30, 27, 32, 26, 29), tail=13, stride=0.86),
    dict(file="unreal_walk.blend", armature="UnrealWalker", naming="unreal", fps=30,
         scale=1.06, root=True, action="Walk_Irregular", kind="walk", first=12,
         lengths=(27, 29, 32, 28, 26, 31, 30), tail=9, stride=0.95),
    dict(file="dance_step.blend", armature="DanceRig", naming="bandai", fps=30,
         scale=1.0, root=False, action="dance_step", kind="dance", first=10,
         lengths=(34, 26, 31, 29, 33), tail=14),
)


def rotation_modes(naming, names):
    """Pose-bone rotation modes per joint for each rig (varied on purpose)."""
    modes = {}
    for j in names:
        if naming == "metarig":
            modes[j] = 'QUATERNION'
        elif naming == "mixamo":
            modes[j] = 'YZX' if j.split("_")[0] in ("thigh", "shin", "foot", "toe") else 'XYZ'
            if j == "forearm_R":
                modes[j] = 'AXIS_ANGLE'
        elif naming == "unreal":
            modes[j] = 'QUATERNION'
            if j.startswith("spine"):
                modes[j] = 'YXZ'
            if j.split("_")[0] in ("thigh", "shin"):
                modes[j] = 'ZYX'
        else:
            modes[j] = 'QUATERNION'
            if j == "foot_R":
                modes[j] = 'XZY'
            if j == "toe_R":
                modes[j] = 'AXIS_ANGLE'
    return modes


def make_rig(spec, extra=0, frame_start=1):
    """Build one rig with its action in the current file; returns (obj, action, contacts)."""
    scene = bpy.context.scene
    scene.render.fps, scene.render.fps_base = int(spec["fps"]), 1.0
    obj, names = build_armature(spec["armature"], spec["naming"], spec["scale"], spec["root"],
                                extra)
    strikes = strikes_from(spec["first"], spec["lengths"])
    last = strikes[-1] + spec["tail"]
    frames = np.arange(frame_start, last + 1, dtype=float)
    pose = Pose(obj, names, len(frames))
    if spec["kind"] == "walk":
        ankles = walk(pose, frames, strikes, spec["stride"] * spec["scale"])
    else:
        ankles = dance(pose, frames, strikes)
    animated = {}
    if spec["root"]:
        # Unreal style: the root carries the ground-projected progress, the pelvis the rest
        hips = pose.heads["hips"]
        root = np.zeros_like(hips)
        root[:, :2] = _smooth(hips[:, :2], 4.0)
        pose.heads["root"] = root
        animated[names["root"]] = {"location"}
    motion, heads = pose.to_motion(spec["fps"], frame_start)
    modes = rotation_modes(spec["naming"], names)
    for j, n in names.items():
        obj.pose.bones[n].rotation_mode = modes[j]
        if j != "root":
            prop = {"QUATERNION": "rotation_quaternion",
                    "AXIS_ANGLE": "rotation_axis_angle"}.get(modes[j], "rotation_euler")
            animated.setdefault(n, set()).add(prop)
    animated[names["hips"]].add("location")
    action, slot = anim_io.write_action(obj, motion, animated, spec["action"])
    anim_io.assign_action(obj, action, slot)
    scene.frame_start, scene.frame_end = int(frames[0]), int(frames[-1])
    # check: the written keys reproduce the planned feet (through the add-on's reader and FK)
    back, _ = anim_io.read_motion(obj, action)
    got = motion_mod.joint_positions(back)
    for side in ("L", "R"):
        i = back.bone_index(names[f"foot_{side}"])
        err = np.max(np.linalg.norm(got[:, i] - ankles[side], axis=1))
        if err > 1e-3:
            raise RuntimeError(f"{spec['file']}: {side} ankle misses its target by {err:.4f} m")
    return obj, action, strikes


def main(argv=None):
    parser = argparse.ArgumentParser(prog="make_sample_rigs.py", description=__doc__.split("\n")[0])
    parser.add_argument("--output-dir", default=os.path.join(_bpy_env.ROOT, "sample_rigs"))
    parser.add_argument("--any-version", action="store_true",
                        help="allow a Blender newer than 4.3 (its files do not open in 4.2)")
    args = parser.parse_args(_bpy_env.script_args() if argv is None else argv)
    if bpy.app.version >= (4, 4, 0) and not args.any_version:
        parser.error(f"Blender {bpy.app.version_string} writes files that Blender 4.2 cannot "
                     "read; run this with the 4.2 wheel (or pass --any-version)")
    os.makedirs(args.output_dir, exist_ok=True)
    known = {}
    for spec in RIGS:
        bpy.ops.wm.read_homefile(use_empty=True)
        obj, action, strikes = make_rig(spec)
        path = os.path.join(args.output_dir, spec["file"])
        bpy.ops.wm.save_as_mainfile(filepath=path, compress=True)
        known[spec["file"]] = {
            "armature": obj.name, "action": action.name, "fps": spec["fps"],
            "frame_range": list(anim_io.action_frame_range(action)), "contacts": strikes,
            "kind": spec["kind"], "naming": spec["naming"]}
        print(f"{path}: {obj.name} / {action.name}, {len(strikes) - 1} cycles "
              f"{list(np.diff(strikes))} at {spec['fps']} fps, "
              f"{os.path.getsize(path) / 1024:.0f} KiB")
    with open(os.path.join(args.output_dir, "contacts.json"), "w") as fh:
        json.dump(known, fh, indent=2)
        fh.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
