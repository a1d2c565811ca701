"""Scene time and action time of an object's active action, through the NLA.

Contacts, predictions and retimed actions live in the frames of the action (its keys and pose
markers); the playhead is a scene frame. The plain active action plays in scene time; in NLA
tweak mode the tweaked strip maps its action onto the scene (strip start, action range, scale,
repeat), which ``AnimData.nla_tweak_strip_time_to_scene`` applies as Blender's own key
editing tools do (Rigify's ``nla_tweak_to_scene`` is the model): through the strip's first
repeat, so a scene frame in a later repeat maps past the action's end.
"""
import math

import bpy
import numpy as np


def _tweaked(obj: bpy.types.Object):
    """``obj``'s AnimData while it is in NLA tweak mode, else None."""
    adt = obj.animation_data if obj is not None else None
    return adt if adt is not None and adt.use_tweak_mode else None


def is_tweaking(obj: bpy.types.Object) -> bool:
    """Whether ``obj`` edits an NLA strip's action in tweak mode."""
    return _tweaked(obj) is not None


def scene_to_action_frame(obj: bpy.types.Object, frame: float) -> float:
    """Frame of ``obj``'s active action that plays at scene frame ``frame``."""
    adt = _tweaked(obj)
    return float(frame) if adt is None else adt.nla_tweak_strip_time_to_scene(frame, invert=True)


def action_to_scene_frame(obj: bpy.types.Object, frame: float) -> float:
    """Scene frame at which ``obj``'s active action plays its frame ``frame`` (in the first
    repeat of a repeated strip)."""
    adt = _tweaked(obj)
    return float(frame) if adt is None else adt.nla_tweak_strip_time_to_scene(frame)


def action_to_scene_frames(obj: bpy.types.Object, frames) -> np.ndarray:
    """:func:`action_to_scene_frame` of every frame of ``frames`` (float array): the mapping
    onto a strip's first repeat is affine, so two frames of it map them all."""
    frames = np.asarray(frames, dtype=np.float64)
    if _tweaked(obj) is None:
        return frames
    at_zero = action_to_scene_frame(obj, 0.0)
    return at_zero + frames * (action_to_scene_frame(obj, 1.0) - at_zero)


def nearest_action_frame(obj: bpy.types.Object, frame: float) -> int:
    """The whole action frame nearest to where scene frame ``frame`` is in ``obj``'s action
    (contacts and grid columns sit on whole frames)."""
    return int(math.floor(scene_to_action_frame(obj, frame) + 0.5))


def set_scene_to_action_frame(scene: bpy.types.Scene, obj: bpy.types.Object,
                              frame: float) -> None:
    """Move the playhead of ``scene`` to where ``obj``'s action plays its frame ``frame``
    (a subframe when a scaled strip puts it between two scene frames)."""
    at = action_to_scene_frame(obj, frame)
    whole = math.floor(at + 1e-6)
    scene.frame_set(int(whole), subframe=max(0.0, at - whole))


def leave_tweak_mode(obj: bpy.types.Object) -> bool:
    """End NLA tweak mode on ``obj`` (its strips stay as they are), so that another action
    can become its active action; True when it was tweaking."""
    adt = _tweaked(obj)
    if adt is None:
        return False
    adt.use_tweak_mode = False
    return True
