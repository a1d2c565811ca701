"""Foot contacts stored as pose markers on the action, so they travel with it.

Right-foot contacts (the retiming anchors) are ``R_contact_###``, left-foot ones
``L_contact_###``. A detected contact's confidence is kept in the action's custom property
``deftnet_confidence_<side>`` ({frame: confidence}); a contact marked by hand has none.
"""
from collections.abc import Sequence

import numpy as np

from .anim_io import require_local

PREFIXES = {"R": "R_contact_", "L": "L_contact_"}


def _confidence_key(side):
    return f"deftnet_confidence_{side}"


def is_contact(marker: "bpy.types.TimelineMarker", side: str = "R") -> bool:
    """True for pose markers this add-on uses as contacts of foot ``side`` ('R' or 'L')."""
    return marker.name.startswith(PREFIXES[side])


def get_contacts(action: "bpy.types.Action", side: str = "R") -> np.ndarray:
    """Sorted contact frames (int array) of foot ``side`` stored on ``action``."""
    return np.array(sorted(m.frame for m in action.pose_markers if is_contact(m, side)),
                    dtype=np.int64)


def get_confidence(action: "bpy.types.Action", side: str = "R") -> dict[int, float]:
    """{frame: confidence} of the detected contacts of foot ``side`` still on ``action``."""
    stored = action.get(_confidence_key(side), {})
    frames = set(int(f) for f in get_contacts(action, side))
    return {int(f): float(c) for f, c in stored.items() if int(f) in frames}


def set_contacts(action: "bpy.types.Action", frames: Sequence[float] | np.ndarray,
                 side: str = "R",
                 confidence: Sequence[float] | np.ndarray | None = None) -> np.ndarray:
    """Replace the contact markers of foot ``side`` of ``action`` with ``frames``
    (deduplicated, in order); ``confidence`` (one per frame) replaces the stored
    confidences, else those of frames that stay are kept."""
    require_local(action, "action")
    kept = get_confidence(action, side) if confidence is None else dict(
        zip((int(f) for f in frames), (float(c) for c in confidence)))
    for marker in [m for m in action.pose_markers if is_contact(m, side)]:
        action.pose_markers.remove(marker)
    frames = sorted({int(f) for f in frames})
    for k, frame in enumerate(frames, start=1):
        marker = action.pose_markers.new(f"{PREFIXES[side]}{k:03d}")
        marker.frame = frame
    kept = {str(f): kept[f] for f in frames if f in kept}
    if kept:
        action[_confidence_key(side)] = kept
    elif _confidence_key(side) in action:
        del action[_confidence_key(side)]
    return np.array(frames, dtype=np.int64)
