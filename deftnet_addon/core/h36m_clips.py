"""Human3.6M files -> 25 fps clips for training and evaluation, original or re-timed.

A file's right-foot contacts and period come from the authors' anchor CSV when it lists the
file (raw 50 Hz frames, period floored: method.md C.1), else they are detected on the
motion with its root kept. The re-timed variant is the shared retimer
(:func:`.retime.retime_motion`) on those contacts, before subsampling (method.md E.11).
Poses are root-zeroed (A.3) and rows 0, 2, 4, ... give 25 fps (A.2). ``joints``:
``"h36m22"`` gives the model's 22 joints with the 32 FK joints in ``Clip.full``;
``"canonical19"`` the add-on's canonical joints.
"""
import os
from collections.abc import Callable, Collection
from typing import Any

import numpy as np

from . import h36m, h36m_layout
from .anchors import anchor_key
from .config import CANONICAL_SKELETON
from .features import canonical_positions
from .mocap import Clip, right_foot_contacts
from .motion import joint_positions
from .period import period_from_contacts
from .retime import resolve_period, retime_motion
from .skeleton import map_bones

RAW_FPS = 50.0
MODEL_FPS = 25.0


def _mapping(motion):
    """Canonical joints of the H3.6M skeleton by its fixed joint names: its zero-rotation
    pose is not a human pose, so it cannot be mapped from structure."""
    return map_bones(motion.bone_names)[1]


def _contacts(rows, skeleton, anchors, key):
    """(contacts in raw frames, period in raw frames or None, source)."""
    if key in anchors:
        period, frames = anchors[key]
        return np.unique(np.asarray(frames, np.float64)), float(period), "anchors"
    motion = h36m.to_motion(rows, skeleton, RAW_FPS, zero_root=False)
    world = canonical_positions(motion, _mapping(motion))
    contacts = right_foot_contacts(world, RAW_FPS).astype(np.float64)
    return contacts, (resolve_period(contacts) if len(contacts) >= 2 else None), "contacts"


def load_clip(path: str, skeleton: dict[str, Any], key: str,
              anchors: dict[str, tuple[int, list[int]]] | None = None, retimed: bool = False,
              joints: str = h36m_layout.SKELETON) -> Clip:
    """One file as a :class:`~.mocap.Clip` at 25 fps; ``key`` names it in the anchor CSV.

    Raises ValueError when a re-timed clip is asked for and fewer than two contacts exist.
    """
    rows = h36m.read_expmap(path)
    contacts, period50, source = _contacts(rows, skeleton, anchors or {}, key)
    motion = h36m.to_motion(rows, skeleton, RAW_FPS)
    if retimed:
        if period50 is None:
            raise ValueError(f"{path}: fewer than two right-foot contacts, cannot re-time")
        result = retime_motion(motion, contacts, period50, up=(0.0, 1.0, 0.0))
        motion, contacts = result.motion, result.contacts - result.contacts[0]
        full = joint_positions(motion)
        period = period50 * MODEL_FPS / RAW_FPS
    else:
        full = h36m.forward_kinematics(rows, skeleton)
        period = period_from_contacts(contacts, RAW_FPS, MODEL_FPS) if len(contacts) >= 2 \
            else np.nan
    if joints == CANONICAL_SKELETON:
        pos, full = canonical_positions(motion, _mapping(motion)), None
    elif joints == h36m_layout.SKELETON:
        pos = h36m_layout.joints22(full)
    else:
        raise ValueError(f"unknown joints {joints!r}")
    sub = slice(None, None, int(RAW_FPS / MODEL_FPS))
    name = os.path.join(os.path.basename(os.path.dirname(path)),
                        os.path.splitext(os.path.basename(path))[0])
    return Clip(name, np.asarray(pos[sub], np.float64), float(period), source,
                np.asarray(contacts) * MODEL_FPS / RAW_FPS, RAW_FPS, retimed,
                None if full is None else np.asarray(full[sub], np.float64))


def load_clips(root: str, skeleton: dict[str, Any], subjects: Collection[str] | None,
               actions: Collection[str] = h36m.ACTIONS,
               anchors: dict[str, tuple[int, list[int]]] | None = None, retimed: bool = False,
               joints: str = h36m_layout.SKELETON,
               log: Callable[[str], object] = print) -> dict[tuple[str, str, int], Clip]:
    """{(subject, action, subact): Clip} of the files under ``root`` (unusable ones logged)."""
    out = {}
    for (subj, action, sub), path in h36m.list_files(root, subjects, actions).items():
        try:
            out[(subj, action, sub)] = load_clip(path, skeleton, anchor_key(subj, action, sub),
                                                 anchors, retimed, joints)
        except ValueError as exc:
            log(f"  skipped {path}: {exc}")
    return out
