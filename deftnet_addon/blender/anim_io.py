"""Action I/O for Blender 4.2 through 5.3, and armature <-> Motion conversion.

4.2/4.3 store F-curves on ``Action.fcurves``; 4.4+ keep them in per-slot channelbags
(4.4/4.5 also expose a legacy proxy for the first slot only, 5.0 removed it). Everything
here goes through :func:`action_fcurves` / :func:`_new_channelbag`, so the rest of the
add-on never touches the version differences. Reading and writing use
``foreach_get``/``foreach_set`` on whole key arrays.
"""
import re

import bpy
import numpy as np

from ..core import quaternions as quat
from ..core.errors import DeftNetError
from ..core.motion import Motion, check_finite, check_sampling, joint_positions, transform_points

SLOTTED = bpy.app.version >= (4, 4, 0)
_PATH = re.compile(r'^pose\.bones\["(.+)"\]\.(\w+)$')
_CHANNELS = {"location": 3, "rotation_quaternion": 4, "rotation_euler": 3,
             "rotation_axis_angle": 4, "scale": 3}


class AnimIOError(DeftNetError, ValueError):
    """An armature or action that cannot be read or written."""


def _slot_for(action, obj):
    adt = obj.animation_data if obj is not None else None
    if adt is not None and adt.action == action and adt.action_slot is not None:
        return adt.action_slot
    for slot in action.slots:
        if slot.target_id_type in {'OBJECT', 'UNSPECIFIED'}:
            return slot
    return None


def action_fcurves(action: "bpy.types.Action",
                   obj: "bpy.types.Object | None" = None) -> "list[bpy.types.FCurve]":
    """F-curves of ``action`` that animate ``obj`` (its assigned slot, or the first object slot)."""
    if not SLOTTED:
        return list(action.fcurves)
    slot = _slot_for(action, obj)
    if slot is None:
        return []
    from bpy_extras import anim_utils
    bag = anim_utils.action_get_channelbag_for_slot(action, slot)
    return list(bag.fcurves) if bag is not None else []


def _new_channelbag(action, obj):
    """Return ``(bag, slot)`` for writing ``obj``'s channels into an empty ``action``."""
    if not SLOTTED:
        return action, None
    slot = action.slots.new(id_type='OBJECT', name=obj.name)
    layer = action.layers[0] if len(action.layers) else action.layers.new("Layer")
    strip = layer.strips[0] if len(layer.strips) else layer.strips.new(type='KEYFRAME')
    return strip.channelbag(slot, ensure=True), slot


def _fcurve_new(bag, data_path, index, group):
    if not SLOTTED:
        return bag.fcurves.new(data_path, index=index, action_group=group)
    if bpy.app.version >= (5, 0, 0):
        return bag.fcurves.new(data_path, index=index, group_name=group)
    fc = bag.fcurves.new(data_path, index=index)
    fc.group = bag.groups.get(group) or bag.groups.new(group)
    return fc


def require_local(id_data: "bpy.types.ID", what: str) -> None:
    """AnimIOError when ``id_data`` is linked from a library (read-only: edits to it would
    not be saved); library overrides and local data pass."""
    if id_data.library is not None:
        raise AnimIOError(f"{what} {id_data.name!r} is linked from {id_data.library.filepath}; "
                          "make it local or add a library override first")


def assign_action(obj: "bpy.types.Object", action: "bpy.types.Action",
                  slot: "bpy.types.ActionSlot | None" = None) -> None:
    """Make ``action`` the active action of ``obj`` (and its slot on 4.4+)."""
    adt = obj.animation_data or obj.animation_data_create()
    adt.action = action
    if SLOTTED:
        slot = slot or _slot_for(action, obj)
        if slot is not None and adt.action_slot != slot:
            adt.action_slot = slot


def sample_fcurve(fc: "bpy.types.FCurve", frames: np.ndarray) -> np.ndarray:
    """Values of ``fc`` at integer ``frames``: straight from the keys when the curve is keyed on
    exactly those frames, else by ``FCurve.evaluate``."""
    n = len(fc.keyframe_points)
    if n == len(frames) and not len(fc.modifiers):
        co = np.empty(2 * n, dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        co = co.reshape(n, 2)
        if np.array_equal(co[:, 0], frames.astype(np.float32)):
            return co[:, 1].astype(np.float64)
    return np.fromiter((fc.evaluate(f) for f in frames), dtype=np.float64, count=len(frames))


def action_frame_range(action: "bpy.types.Action") -> tuple[int, int]:
    """Integer (first, last) frame of an action's keys (its manual range when set)."""
    start, end = action.frame_range
    return int(np.floor(start + 0.5)), int(np.floor(end + 0.5))


def _ordered_bones(armature):
    bones = list(armature.data.bones)
    order, placed = [], set()
    while len(order) < len(bones):
        progressed = False
        for b in bones:
            if b.name not in placed and (b.parent is None or b.parent.name in placed):
                order.append(b)
                placed.add(b.name)
                progressed = True
        if not progressed:
            raise AnimIOError("armature bone hierarchy has a cycle")
    return order


def armature_action(obj: "bpy.types.Object | None") -> "tuple[bpy.types.Object, bpy.types.Action]":
    """``(obj, action)`` for an armature with an active action; AnimIOError otherwise."""
    if obj is None or obj.type != 'ARMATURE':
        raise AnimIOError("Select an armature first")
    action = obj.animation_data.action if obj.animation_data else None
    if action is None:
        raise AnimIOError(f"armature {obj.name!r} has no active action")
    return obj, action


def keys_bones(action: "bpy.types.Action", obj: "bpy.types.Object") -> bool:
    """True when ``action`` keys at least one bone of armature ``obj``."""
    bones = obj.data.bones
    for fc in action_fcurves(action, obj):
        m = _PATH.match(fc.data_path)
        if m and bpy.utils.unescape_identifier(m.group(1)) in bones:
            return True
    return False


def armature_actions(obj: "bpy.types.Object") -> "list[bpy.types.Action]":
    """The actions of armature ``obj``: its active action, its NLA strips' actions (glTF
    animations) and actions kept only by a fake user (FBX takes, a library of clips) that key
    its bones; periodic actions this add-on wrote are left out."""
    adt = obj.animation_data
    candidates = [adt.action] if adt is not None else []
    if adt is not None:
        candidates += [s.action for t in adt.nla_tracks for s in t.strips]
    candidates += [a for a in bpy.data.actions if a.users == int(a.use_fake_user)]
    found = []
    for action in candidates:
        if action is not None and action not in found and "deftnet_source" not in action \
                and keys_bones(action, obj):
            found.append(action)
    return found


def _sample_channels(obj, curves, names, frames):
    """``(values, animated)``: every transform channel of the bones ``names`` at ``frames``
    ({property: (F, B, n)}, the pose's static value where the action keys nothing) and
    {bone: keyed properties}."""
    index = {n: i for i, n in enumerate(names)}
    pose = obj.pose.bones
    values = {}
    for prop in _CHANNELS:
        static = np.array([list(getattr(pose[n], prop)) for n in names], dtype=np.float64)
        values[prop] = np.broadcast_to(static, (len(frames),) + static.shape).copy()
    animated = {}
    for fc in curves:
        m = _PATH.match(fc.data_path)
        if not m:
            continue
        bone, prop = bpy.utils.unescape_identifier(m.group(1)), m.group(2)
        if bone not in index or prop not in _CHANNELS or fc.array_index >= _CHANNELS[prop]:
            continue
        values[prop][:, index[bone], fc.array_index] = sample_fcurve(fc, frames)
        animated.setdefault(bone, set()).add(prop)
    return values, animated


def _rotations(pose, names, values):
    """Quaternions (F, B, 4) of the bones ``names`` from the sampled channels of each bone's
    rotation mode."""
    rotations = np.empty(values["location"].shape[:2] + (4,))
    for i, name in enumerate(names):
        mode = pose[name].rotation_mode
        if mode == 'QUATERNION':
            rotations[:, i] = quat.normalize(values["rotation_quaternion"][:, i])
        elif mode == 'AXIS_ANGLE':
            aa = values["rotation_axis_angle"][:, i]
            rotations[:, i] = quat.from_axis_angle(aa[:, 1:], aa[:, 0])
        else:
            rotations[:, i] = quat.from_euler(values["rotation_euler"][:, i], mode)
    return rotations


def read_motion(obj: "bpy.types.Object | None", action: "bpy.types.Action | None" = None,
                frame_range: tuple[int, int] | None = None) -> tuple[Motion, dict[str, set[str]]]:
    """Sample ``action`` (default: the active one) on ``obj`` into a Motion at every frame.

    Returns ``(motion, animated)`` where ``animated`` maps bone name to the set of channel
    properties the action keys, so a new action can key exactly the same channels.
    """
    if action is None:
        obj, action = armature_action(obj)
    elif obj is None or obj.type != 'ARMATURE':
        raise AnimIOError("Select an armature first")
    curves = action_fcurves(action, obj)
    if not curves:
        raise AnimIOError(f"action {action.name!r} has no keys for {obj.name!r}")
    first, last = frame_range or action_frame_range(action)
    what = f"action {action.name!r}"
    check_sampling(scene_fps(bpy.context.scene), last - first + 1, what)
    frames = np.arange(first, last + 1, dtype=np.float64)
    bones = _ordered_bones(obj)
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    values, animated = _sample_channels(obj, curves, names, frames)
    check_finite({p: values[p] for b in animated.values() for p in b}, names, frames, what)
    rotations = _rotations(obj.pose.bones, names, values)
    motion = Motion(
        fps=scene_fps(bpy.context.scene), bone_names=names,
        parents=np.array([index[b.parent.name] if b.parent else -1 for b in bones]),
        rest=np.array([np.array(b.matrix_local) for b in bones]),
        lengths=np.array([b.length for b in bones]),
        rotations=quat.make_continuous(rotations, axis=0),
        locations=values["location"], scales=values["scale"], frame_start=float(first),
        connected=np.array([b.use_connect for b in bones]))
    return motion, animated


def scene_fps(scene: "bpy.types.Scene") -> float:
    """Frames per second of ``scene`` (fps / fps_base)."""
    return scene.render.fps / scene.render.fps_base


def _rotation_channels(motion, i, mode):
    q = motion.rotations[:, i]
    if mode == 'QUATERNION':
        return "rotation_quaternion", quat.make_continuous(q, axis=0)
    if mode == 'AXIS_ANGLE':
        angle, axis = quat.to_axis_angle(q)
        # keep the axis continuous through the rest pose: flip (axis, angle) together
        dots = np.sum(axis[1:] * axis[:-1], axis=1)
        flips = np.concatenate(([1.0], np.cumprod(np.where(dots < 0.0, -1.0, 1.0))))
        return "rotation_axis_angle", np.concatenate(((angle * flips)[:, None],
                                                      axis * flips[:, None]), axis=1)
    return "rotation_euler", np.unwrap(quat.to_euler(q, mode), axis=0)


def write_action(obj: "bpy.types.Object", motion: Motion, animated: dict[str, set[str]],
                 name: str, cyclic: bool = False,
                 offset_bone: str | None = None
                 ) -> "tuple[bpy.types.Action, bpy.types.ActionSlot | None]":
    """Write ``motion`` into a new action ``name`` keyed on every frame (LINEAR keys).

    animated: {bone: {channel props}} to key (bones' current rotation modes pick the
    rotation channels); cyclic: mark the frame range cyclic and add Cycles modifiers;
    offset_bone: bone whose location cycles repeat with offset, so forward progress continues.
    """
    action = bpy.data.actions.new(name)
    bag, slot = _new_channelbag(action, obj)
    frames = motion.frames.astype(np.float32)
    co = np.empty((len(frames), 2), dtype=np.float32)
    co[:, 0] = frames
    linear = bpy.types.Keyframe.bl_rna.properties["interpolation"].enum_items["LINEAR"].value
    interp = np.full(len(frames), linear, dtype=np.int32)
    for i, bone in enumerate(motion.bone_names):
        props = animated.get(bone)
        if not props:
            continue
        channels = []
        if props & {"rotation_quaternion", "rotation_euler", "rotation_axis_angle"}:
            channels.append(_rotation_channels(motion, i, obj.pose.bones[bone].rotation_mode))
        if "location" in props:
            channels.append(("location", motion.locations[:, i]))
        if "scale" in props:
            channels.append(("scale", motion.scales[:, i]))
        path_prefix = f'pose.bones["{bpy.utils.escape_identifier(bone)}"].'
        for prop, data in channels:
            for axis in range(data.shape[1]):
                fc = _fcurve_new(bag, path_prefix + prop, axis, bone)
                kp = fc.keyframe_points
                kp.add(len(frames))
                co[:, 1] = data[:, axis]
                flat = co.ravel()
                kp.foreach_set("co", flat)
                # keys go in already sorted and LINEAR, so instead of fc.update() (a sort and
                # a handle recalculation, the slowest step here) the handles sit on their keys
                kp.foreach_set("handle_left", flat)
                kp.foreach_set("handle_right", flat)
                kp.foreach_set("interpolation", interp)
                if cyclic:
                    mod = fc.modifiers.new('CYCLES')
                    if prop == "location" and bone == offset_bone:
                        mod.mode_before = mod.mode_after = 'REPEAT_OFFSET'
    action.use_frame_range = True
    action.frame_start, action.frame_end = float(frames[0]), float(frames[-1])
    action.use_cyclic = bool(cyclic)
    return action, slot


def world_joint_positions(obj: "bpy.types.Object", motion: Motion) -> np.ndarray:
    """World-space bone heads (F, B, 3) of ``motion`` on armature object ``obj``."""
    return transform_points(np.array(obj.matrix_world), joint_positions(motion))
