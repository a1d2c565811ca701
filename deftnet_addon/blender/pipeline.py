"""Contact detection and retiming on Blender armatures: the steps shared by the operators
and the headless batch script."""
import numpy as np

from ..core import contacts as core_contacts
from ..core import retime as core_retime
from ..core import skeleton
from ..core.motion import joint_positions, subset
from . import anim_io, markers


def armature_up(obj):
    """Up axis of world space expressed in the armature's space."""
    inv = np.linalg.inv(np.array(obj.matrix_world)[:3, :3])
    up = inv @ np.array([0.0, 0.0, 1.0])
    return up / np.linalg.norm(up)


def foot_bones(obj, foot_override="", side="r"):
    """(foot, toe-or-None, hip-or-None) bone names of the ``side`` ('r'/'l') leg of ``obj``."""
    names = [b.name for b in obj.data.bones]
    foot = skeleton.find_bone(names, f"ankle_{side}", foot_override or None)
    bone = obj.data.bones[foot]
    toe = next((c.name for c in bone.children), None)
    if toe is None:
        try:
            toe = skeleton.find_bone(names, f"toe_{side}")
        except skeleton.MappingError:
            toe = None
    try:
        hip = skeleton.find_bone(names, f"hip_{side}")
    except skeleton.MappingError:
        hip = None
    return foot, toe, hip


def leg_length(obj, foot, hip):
    """Rest length from hip to ankle (falls back to the foot's parent chain)."""
    bones = obj.data.bones
    head = lambda n: np.array(bones[n].head_local)
    if hip is None:
        parent = bones[foot].parent
        hip = parent.parent.name if parent is not None and parent.parent is not None else None
    if hip is None:
        return None
    return float(np.linalg.norm(head(foot) - head(hip)))


def _legs(obj, foot_override, with_left):
    """{side: (foot, toe, hip)} of the right leg and, when the rig maps one, the left leg."""
    legs = {"R": foot_bones(obj, foot_override)}
    if with_left:
        try:
            legs["L"] = foot_bones(obj, side="l")
        except skeleton.MappingError:
            pass                      # a rig without a left foot: right-foot contacts only
    return legs


def detect_feet(obj, action=None, foot_override="", with_left=True):
    """{'R': Contacts, 'L': Contacts} (left only when the rig has a left foot) of ``action``,
    ``frames`` in the action's frames; :class:`core.contacts.Contacts` holds a confidence each."""
    motion, _ = anim_io.read_motion(obj, action)
    legs = _legs(obj, foot_override, with_left)
    motion = subset(motion, [b for foot, toe, _ in legs.values() for b in (foot, toe) if b])
    heads, tails = joint_positions(motion, tails=True)           # FK of the leg chains only
    up = armature_up(obj)
    found = {}
    for side, (foot, toe, hip) in legs.items():
        f = motion.bone_index(foot)
        toe_pos = tails[:, f] if toe is None else heads[:, motion.bone_index(toe)]
        c = core_contacts.find_contacts(heads[:, f], toe_pos, fps=motion.fps, up=up,
                                        leg_length=leg_length(obj, foot, hip))
        found[side] = core_contacts.Contacts(c.frames + motion.frame_start, c.confidence)
    return found


def detect(obj, action=None, foot_override=""):
    """Detected right-foot contact frames of ``action`` on armature ``obj``."""
    return detect_feet(obj, action, foot_override, with_left=False)["R"].frames


def root_index(motion):
    """Index of the bone carrying root motion: the first bone whose location is animated."""
    moving = np.flatnonzero(np.ptp(motion.locations, axis=0).max(axis=1) > 1e-9)
    return int(moving[0]) if len(moving) else int(np.flatnonzero(motion.parents < 0)[0])


def retime(obj, action, period_mode="MEDIAN", period=None, bpm=None, beats_per_cycle=2.0,
           in_place=False, loop=False, name=None, progress=None, contacts=None):
    """Write a new periodic action from ``action``'s contacts; the source stays untouched.

    contacts: source frames to use instead of the action's contact markers;
    progress: optional callable taking a fraction 0..1.
    Returns ``(new_action, slot, result)`` with ``result`` a :class:`core.retime.RetimeResult`.
    """
    report = progress or (lambda fraction: None)
    contacts = markers.get_contacts(action) if contacts is None else np.asarray(contacts)
    first, last = anim_io.action_frame_range(action)
    core_contacts.validate_contacts(contacts, first, last)
    motion, animated = anim_io.read_motion(obj, action)
    p = core_retime.resolve_period(contacts, period_mode, frames=period, bpm=bpm,
                                   beats_per_cycle=beats_per_cycle, fps=motion.fps)
    report(0.4)
    root = root_index(motion)
    result = core_retime.retime_motion(motion, contacts, p, in_place=in_place, loop=loop,
                                       root=root, up=armature_up(obj))
    report(0.7)
    new_action, slot = anim_io.write_action(
        obj, result.motion, animated, name or f"{action.name}.periodic",
        cyclic=loop, offset_bone=None if in_place else motion.bone_names[root])
    markers.set_contacts(new_action, result.contacts)
    new_action["deftnet_source"] = action.name
    new_action["deftnet_period"] = float(p)
    report(1.0)
    return new_action, slot, result


def show_result(obj, scene, new_action, slot, result, loop):
    """Assign the periodic action to ``obj`` and fit the scene's range to its cycles."""
    anim_io.assign_action(obj, new_action, slot)
    scene.frame_start = int(result.contacts[0])
    # a seamless loop's last frame repeats its first: play up to the frame before it
    scene.frame_end = int(result.contacts[-1]) - (1 if loop else 0)
