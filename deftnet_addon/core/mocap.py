"""Mocap clips for training and evaluation: BVH -> canonical 25 fps positions, contacts, period.

A clip's positions are Y-up millimetres at the model rate, start-aligned (sample 0 is the
source's first frame). The re-timed variant comes from :func:`.retime.retime_motion` on
contacts found by :func:`.contacts.detect_contacts` (never a second retimer): every
contact-to-contact cycle lasts the clip's median cycle, frames outside the first and last
contact are dropped.
"""
import fnmatch
import os
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .bvh import read_bvh
from .contacts import detect_contacts
from .features import canonical_positions, resample, world_to_yup_mm
from .motion import Motion, transform_points
from .period import estimate_period, period_from_contacts
from .retime import resolve_period, retime_motion
from .rig_mapping import map_motion
from .rig_presets import fit_preset
from .skeleton import CANONICAL_JOINTS

_J = {name: i for i, name in enumerate(CANONICAL_JOINTS)}


@dataclass
class Clip:
    """One motion at the model rate: positions (F, J, 3) Y-up mm, period in model frames.

    full: the 32 FK joints (F, 32, 3) of a Human3.6M clip, for the paper's metric.
    """
    name: str
    positions: np.ndarray
    period: float
    period_source: str
    contacts: np.ndarray
    source_fps: float
    retimed: bool = False
    full: np.ndarray = None


def right_foot_contacts(positions: np.ndarray, fps: float,
                        up: ArrayLike = (0.0, 1.0, 0.0)) -> np.ndarray:
    """Right-foot contact sample indices of canonical positions (F, J, 3)."""
    leg = float(np.median(np.linalg.norm(positions[:, _J["hip_r"]] - positions[:, _J["ankle_r"]],
                                         axis=-1)))
    return np.asarray(detect_contacts(positions[:, _J["ankle_r"]], positions[:, _J["toe_r"]],
                                      fps, up=up, leg_length=leg), dtype=np.int64)


def load_bvh_clip(path: str, model_fps: float = 25.0, retimed: bool = False,
                  unit_to_mm: float = 10.0, mapping: dict[str, str] | None = None) -> Clip:
    """Read a Y-up BVH into a :class:`Clip` (re-timed on detected contacts if ``retimed``).

    mapping: {joint: bone} (a preset: bones matched ignoring case and namespace), by default
    found from the skeleton. Raises ValueError when a
    re-timed clip is asked for and fewer than two contacts exist, MappingError (a ValueError)
    when the rig cannot be mapped.
    """
    motion = read_bvh(path)
    if mapping is None:
        mapping = map_motion(motion).bones
    else:
        mapping = fit_preset(mapping, motion.bone_names)
    return clip_from_motion(motion, os.path.basename(path), mapping, model_fps, retimed,
                            unit_to_mm)


def clip_from_motion(motion: Motion, name: str, mapping: dict[str, str],
                     model_fps: float = 25.0, retimed: bool = False, unit_to_mm: float = 10.0,
                     to_world: ArrayLike | None = None, up_axis: int = 1) -> Clip:
    """A :class:`Clip` of ``motion`` with the canonical joints at ``mapping`` {joint: bone}.

    to_world: 4x4 matrix from the motion's space to a world whose up axis is ``up_axis``
    (identity: the motion is in a Y-up world, as a BVH is); unit_to_mm: millimetres per unit
    of that world. Raises ValueError as :func:`load_bvh_clip` does.
    """
    to_world = np.eye(4) if to_world is None else np.asarray(to_world, dtype=np.float64)
    up = np.eye(3)[up_axis]
    up_motion = np.linalg.solve(to_world[:3, :3], up)
    world_of = lambda m: transform_points(to_world, canonical_positions(m, mapping))
    world = world_of(motion)
    contacts = right_foot_contacts(world, motion.fps, up=up)
    if retimed:
        if len(contacts) < 2:
            raise ValueError(f"{name}: fewer than two right-foot contacts, cannot re-time")
        period_src = resolve_period(contacts.astype(np.float64))
        result = retime_motion(motion, contacts.astype(np.float64), period_src,
                               up=tuple(up_motion / np.linalg.norm(up_motion)))
        world = world_of(result.motion)
        contacts = np.asarray(result.contacts, np.float64) - result.contacts[0]
        period, source = period_src * model_fps / motion.fps, "retimed"
    else:
        period = period_from_contacts(contacts, motion.fps, model_fps)
        source = "contacts"
    pos = world_to_yup_mm(resample(world, motion.fps, model_fps, end_aligned=False),
                          up_axis, unit_to_mm)
    if period is None:
        period, _ = estimate_period(pos, model_fps)
        source = "estimated"
    return Clip(name, pos, float(period) if period else float("nan"), source,
                np.asarray(contacts, np.float64) * model_fps / motion.fps, motion.fps, retimed)


def list_bvh(root: str, extensions: tuple[str, ...] = (".bvh",)) -> list[str]:
    """Sorted relative paths of the motion files under ``root`` (.bvh by default)."""
    out = []
    for folder, _, files in os.walk(root):
        for f in files:
            if f.lower().endswith(extensions):
                out.append(os.path.relpath(os.path.join(folder, f), root))
    return sorted(out)


def split_of(name: str, split: Mapping[str, Iterable[str]]) -> str | None:
    """'train', 'validation', 'test' or None for a file name, from glob patterns."""
    base = os.path.basename(name)
    for part in ("test", "validation", "train"):
        if any(fnmatch.fnmatch(base, pat) for pat in split.get(part, ())):
            return part
    return None


def window_ends(length: int, history: int, future: int, stride: int = 1) -> np.ndarray:
    """Last-observed indices e with ``e + 1 >= history`` and ``e + future < length``."""
    first = history - 1
    last = length - future - 1
    if last < first:
        return np.zeros(0, dtype=np.int64)
    return np.arange(first, last + 1, stride, dtype=np.int64)
