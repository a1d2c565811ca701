"""Right-foot contacts stored as pose markers on the action, so they travel with it."""
import numpy as np

from .anim_io import require_local

CONTACT_PREFIX = "R_contact_"


def is_contact(marker):
    """True for pose markers this add-on uses as right-foot contacts."""
    return marker.name.startswith(CONTACT_PREFIX)


def get_contacts(action):
    """Sorted contact frames (int array) stored on ``action``."""
    return np.array(sorted(m.frame for m in action.pose_markers if is_contact(m)), dtype=np.int64)


def set_contacts(action, frames):
    """Replace the contact markers of ``action`` with ``frames`` (deduplicated, in order)."""
    require_local(action, "action")
    for marker in [m for m in action.pose_markers if is_contact(m)]:
        action.pose_markers.remove(marker)
    frames = sorted({int(f) for f in frames})
    for k, frame in enumerate(frames, start=1):
        marker = action.pose_markers.new(f"{CONTACT_PREFIX}{k:03d}")
        marker.frame = frame
    return np.array(frames, dtype=np.int64)
