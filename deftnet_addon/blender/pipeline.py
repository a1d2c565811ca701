"""Contact detection and retiming on Blender armatures: the steps shared by the operators
and the headless batch script."""
import numpy as np

from ..core import contacts as core_contacts
from ..core import retime as core_retime
from ..core import rig_mapping as core_mapping
from ..core.motion import joint_positions, subset
from ..core.skeleton import CANONICAL_JOINTS, MappingError
from . import anim_io, markers, nla_time


def armature_up(obj):
    """Up axis of world space expressed in the armature's space."""
    inv = np.linalg.inv(np.array(obj.matrix_world)[:3, :3])
    up = inv @ np.array([0.0, 0.0, 1.0])
    return up / np.linalg.norm(up)


def _action_poses(obj, action, names):
    """(heads, tails) of ``names`` at the first, middle and last frame of ``action``."""
    first, last = anim_io.action_frame_range(action)
    poses = []
    for frame in sorted({first, (first + last) // 2, last}):
        motion, _ = anim_io.read_motion(obj, action, (frame, frame))
        heads, tails = joint_positions(motion, tails=True)
        order = [motion.bone_index(n) for n in names]
        poses.append((heads[0][order], tails[0][order]))
    return poses


def auto_mapping(obj, action=None):
    """:class:`core.rig_mapping.RigMapping` of armature ``obj`` found from its bones' rest pose,
    current pose and three frames of ``action`` (default: the active one), whichever maps
    most confidently. Raises MappingError with what was found when it is no biped."""
    bones = list(obj.data.bones)
    names = [b.name for b in bones]
    index = {n: i for i, n in enumerate(names)}
    parents = [index[b.parent.name] if b.parent else -1 for b in bones]
    vec = lambda items, attr: np.array([list(getattr(x, attr)) for x in items], dtype=np.float64)
    pose = [obj.pose.bones[n] for n in names]
    poses = [(vec(bones, "head_local"), vec(bones, "tail_local")),
             (vec(pose, "head"), vec(pose, "tail"))]
    action = action or (obj.animation_data.action if obj.animation_data else None)
    if action is not None:
        try:
            poses += _action_poses(obj, action, names)
        except anim_io.AnimIOError:
            pass                                   # an action without keys for this rig
    return core_mapping.map_poses(names, parents, poses, [b.use_deform for b in bones])


def stored_mapping(obj):
    """{joint: bone} of the rows of ``obj``'s mapping table that name a bone ({} if none)."""
    settings = getattr(obj, "deftnet", None)        # absent when the add-on is not registered
    rows = settings.mapping if settings is not None else ()
    return {row.joint: row.bone for row in rows if row.joint in CANONICAL_JOINTS and row.bone}


def store_mapping(obj, found):
    """Write a RigMapping (or a {joint: bone} dict, e.g. a preset) into ``obj``'s table."""
    settings = obj.deftnet
    is_found = isinstance(found, core_mapping.RigMapping)
    bones = found.bones if is_found else found
    settings.mapping.clear()
    for joint in CANONICAL_JOINTS:
        row = settings.mapping.add()
        row.joint, row.bone = joint, bones.get(joint, "")
        row.confidence = found.confidence[joint] if is_found else 1.0
        row.guessed = bool(found.guessed[joint]) if is_found else False
    settings.mapping_confidence = found.overall if is_found else "preset"


def rig_mapping(obj, mapping=None, joints=CANONICAL_JOINTS):
    """{joint: bone} of ``joints`` on armature ``obj``: ``mapping`` (e.g. a preset, or one
    overridden joint) over the armature's mapping table, joints left empty found
    automatically. Raises MappingError for a bone the armature lacks or a rig that cannot
    be mapped."""
    chosen = stored_mapping(obj)
    chosen.update({j: b for j, b in (mapping or {}).items() if b})
    missing = [j for j in joints if not chosen.get(j)]
    if missing:
        found = auto_mapping(obj).bones
        chosen.update({j: found[j] for j in missing})
    for joint in joints:
        if chosen[joint] not in obj.data.bones:
            raise MappingError(f"mapping bone {chosen[joint]!r} not found in the armature "
                               f"(joint {joint})")
    return {j: chosen[j] for j in joints}


def mapping_confidence(obj, mapping=None):
    """How the mapping of ``obj`` came about: 'preset' (``mapping`` names every joint),
    'edited' (it names some), the table's state when it is complete ('high', 'medium',
    'low', 'preset', 'edited'), else the automatic mapping's confidence."""
    if mapping:
        return "preset" if all(mapping.get(j) for j in CANONICAL_JOINTS) else "edited"
    settings = getattr(obj, "deftnet", None)
    if settings is not None and len(stored_mapping(obj)) == len(CANONICAL_JOINTS):
        return settings.mapping_confidence or "edited"
    return auto_mapping(obj).overall


def foot_bones(obj, side="r", mapping=None):
    """(ankle, toe, hip) bone names of one leg (``side`` 'l' or 'r') of armature ``obj``."""
    joints = [f"ankle_{side}", f"toe_{side}", f"hip_{side}"]
    bones = rig_mapping(obj, mapping, joints)
    return tuple(bones[j] for j in joints)


def leg_length(obj, foot, hip):
    """Rest length from hip to ankle."""
    bones = obj.data.bones
    return float(np.linalg.norm(np.array(bones[foot].head_local) - np.array(bones[hip].head_local)))


def _legs(obj, mapping, with_left):
    """{side: (ankle, toe, hip)} of the right leg and, when the rig maps one, the left leg."""
    legs = {"R": foot_bones(obj, "r", mapping)}
    if with_left:
        try:
            legs["L"] = foot_bones(obj, "l", mapping)
        except MappingError:
            pass                      # a rig without a left foot: right-foot contacts only
    return legs


def detect_feet(obj, action=None, mapping=None, with_left=True):
    """{'R': Contacts, 'L': Contacts} (left only when the rig has a left foot) of ``action``,
    ``frames`` in the action's frames (bones from :func:`rig_mapping` with ``mapping``);
    :class:`core.contacts.Contacts` holds a confidence each."""
    motion, _ = anim_io.read_motion(obj, action)
    legs = _legs(obj, mapping, with_left)
    motion = subset(motion, [b for leg in legs.values() for b in leg])   # FK of the legs only
    heads = joint_positions(motion)
    up = armature_up(obj)
    found = {}
    for side, (foot, toe, hip) in legs.items():
        c = core_contacts.find_contacts(heads[:, motion.bone_index(foot)],
                                        heads[:, motion.bone_index(toe)], fps=motion.fps, up=up,
                                        leg_length=leg_length(obj, foot, hip))
        found[side] = core_contacts.Contacts(c.frames + motion.frame_start, c.confidence)
    return found


def detect(obj, action=None, mapping=None):
    """Detected right-foot contact frames of ``action`` on armature ``obj``."""
    return detect_feet(obj, action, mapping, with_left=False)["R"].frames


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
    anim_io.require_local(obj, "armature")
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


def show_result(obj, scene, new_action, slot, result, loop) -> bool:
    """Make the periodic action ``obj``'s active action and fit the scene's range to its cycles.
    In NLA tweak mode the tweaked strip keeps its own action (it cannot be swapped while
    tweaked), so tweak mode ends first and the new action plays on top of the NLA, in scene
    time (its frames are the scene's); returns whether tweak mode ended."""
    left_tweak = nla_time.leave_tweak_mode(obj)
    anim_io.assign_action(obj, new_action, slot)
    scene.frame_start = int(result.contacts[0])
    # a seamless loop's last frame repeats its first: play up to the frame before it
    scene.frame_end = int(result.contacts[-1]) - (1 if loop else 0)
    return left_tweak
