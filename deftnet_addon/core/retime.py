"""Periodic re-timing: every contact-to-contact cycle resampled to one period.

The output timeline puts contact k on frame ``start + round(k * P)``; with an integer P
that is exactly ``start + k*P``, and with a fractional P (a music tempo) consecutive cycles
alternate between the two neighbouring integer lengths so that every contact stays within
half a frame of the beat grid and the drift never accumulates. Each output frame maps
piecewise-linearly back to a source time; rotations are slerped, locations and scales
lerped, so the pose at every contact equals the source pose at that contact.
"""
from dataclasses import dataclass

from collections.abc import Sequence

import numpy as np
from numpy.typing import ArrayLike

from . import quaternions as quat
from .contacts import ContactError, validate_contacts
from .errors import DeftNetError
from .motion import Motion

PERIOD_MODES = ("MEDIAN", "FRAMES", "BPM")
MAX_STRETCH = 10.0        # a period may be at most this many times the longest source cycle


class RetimeError(DeftNetError, ValueError):
    """Retiming parameters that cannot work."""


@dataclass
class RetimeResult:
    """Outcome of :func:`retime_motion`.

    motion: the new Motion on the uniform timeline; contacts: output contact frames;
    period: frames per cycle (may be fractional); source_times: source frame of every
    output frame; cycle_lengths: source cycle lengths in frames.
    """
    motion: object
    contacts: np.ndarray
    period: float
    source_times: np.ndarray
    cycle_lengths: np.ndarray


def resolve_period(contacts: Sequence[float] | np.ndarray, mode: str = "MEDIAN",
                   frames: float | None = None, bpm: float | None = None,
                   beats_per_cycle: float = 2.0, fps: float | None = None) -> float:
    """Period in frames for ``mode``: the median source cycle, a frame count, or a tempo."""
    if mode == "MEDIAN":
        if len(contacts) < 2:
            raise ContactError("need at least two contacts to measure a cycle")
        period = float(np.floor(np.median(np.diff(contacts)) + 0.5))
    elif mode == "FRAMES":
        if frames is None:
            raise RetimeError("no period given")
        period = float(frames)
    elif mode == "BPM":
        if bpm is None or not bpm > 0:
            raise RetimeError(f"tempo must be above 0 BPM, got {bpm}")
        if not beats_per_cycle > 0:
            raise RetimeError(f"beats per cycle must be above 0, got {beats_per_cycle}")
        if not fps or fps <= 0:
            raise RetimeError("a frame rate is needed for a tempo")
        period = beats_per_cycle * 60.0 * fps / bpm
    else:
        raise RetimeError(f"unknown period mode {mode!r}; use one of {', '.join(PERIOD_MODES)}")
    if not period >= 2.0:
        raise RetimeError(f"period must be at least 2 frames, got {period:g}")
    longest = float(np.max(np.diff(contacts))) if len(contacts) >= 2 else period
    if not period <= MAX_STRETCH * longest:
        raise RetimeError(f"period {period:g} frames would stretch the longest cycle "
                          f"({longest:g} frames) more than {MAX_STRETCH:g}x")
    return period


def cycle_boundaries(num_cycles: int, period: float, start: float = 0.0) -> np.ndarray:
    """Integer output frames of the contacts: ``start + round(k*period)`` for k = 0..num_cycles."""
    k = np.arange(num_cycles + 1, dtype=np.float64)
    return np.floor(start + k * period + 0.5)


def sample_motion(motion: Motion, times: ArrayLike) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Motion channels at fractional source frames ``times`` (slerp rotations, lerp the rest)."""
    t = np.clip(np.asarray(times, dtype=np.float64) - motion.frame_start, 0, motion.num_frames - 1)
    lo = np.floor(t).astype(np.int64)
    hi = np.minimum(lo + 1, motion.num_frames - 1)
    frac = (t - lo)[:, None]
    rot = quat.make_continuous(motion.rotations, axis=0)
    rotations = quat.slerp(rot[lo], rot[hi], np.broadcast_to(frac, rot[lo].shape[:-1]))
    exact = frac[:, 0] == 0.0
    rotations[exact] = quat.normalize(rot[lo[exact]])
    lerp = lambda a: a[lo] * (1.0 - frac[..., None]) + a[hi] * frac[..., None]
    return rotations, lerp(motion.locations), lerp(motion.scales)


def _make_in_place(locations, boundaries, root, rest_rot, up):
    """Remove the root's horizontal progress cycle by cycle, keeping its sway."""
    out = locations.copy()
    arm = locations[:, root] @ rest_rot.T
    up = up / np.linalg.norm(up)
    horizontal = arm - np.outer(arm @ up, up)
    idx = (boundaries - boundaries[0]).astype(np.int64)
    frames = np.arange(len(arm), dtype=np.float64)
    ramp = np.stack([np.interp(frames, idx, horizontal[idx, i]) for i in range(3)], 1)
    arm = arm - ramp + horizontal[0]
    out[:, root] = arm @ rest_rot
    return out


def _close_loop(rotations, locations, scales, root, rest_rot, up, keep_root_progress):
    """Spread the end-to-start pose difference over the clip so the last frame equals the first."""
    n = len(rotations)
    u = np.linspace(0.0, 1.0, n)
    delta = quat.multiply(rotations[0], quat.conjugate(rotations[-1]))        # (B, 4)
    ident = np.zeros_like(delta)
    ident[:, 0] = 1.0
    corr = quat.slerp(np.broadcast_to(ident, rotations.shape), np.broadcast_to(delta, rotations.shape),
                      np.broadcast_to(u[:, None], rotations.shape[:-1]))
    rotations = quat.make_continuous(quat.multiply(corr, rotations), axis=0)
    loc_delta = locations[0] - locations[-1]
    if keep_root_progress:
        arm = loc_delta[root] @ rest_rot.T
        up = up / np.linalg.norm(up)
        loc_delta[root] = (np.outer(arm @ up, up)[0]) @ rest_rot
    locations = locations + u[:, None, None] * loc_delta
    scales = scales + u[:, None, None] * (scales[0] - scales[-1])
    return rotations, locations, scales


def retime_motion(motion: Motion, contacts: ArrayLike, period: float, start: float | None = None,
                  in_place: bool = False, loop: bool = False, root: int = 0,
                  up: ArrayLike = (0.0, 0.0, 1.0)) -> RetimeResult:
    """Resample ``motion`` so every contact-to-contact cycle lasts ``period`` frames.

    contacts: source frames, strictly increasing, inside the motion; start: output frame of
    the first contact (default: that contact's own frame, rounded); in_place: remove the
    root's horizontal progress; loop: make the last frame match the first so the action
    cycles seamlessly (the root keeps its forward progress unless ``in_place``);
    root: index of the bone carrying root motion; up: up axis in armature space.
    """
    c = validate_contacts(contacts, motion.frame_start, motion.frame_start + motion.num_frames - 1)
    if not period >= 2.0:
        raise RetimeError(f"period must be at least 2 frames, got {period:g}")
    start = float(np.floor(c[0] + 0.5)) if start is None else float(start)
    bounds = cycle_boundaries(len(c) - 1, period, start)
    out_frames = np.arange(bounds[0], bounds[-1] + 1.0)
    times = np.interp(out_frames, bounds, c)
    rotations, locations, scales = sample_motion(motion, times)
    up = np.asarray(up, dtype=np.float64)
    rest_rot = motion.rest[root][:3, :3]          # root bone space -> armature
    if in_place:
        locations = _make_in_place(locations, bounds, root, rest_rot, up)
    if loop:
        rotations, locations, scales = _close_loop(rotations, locations, scales, root, rest_rot,
                                                   up, keep_root_progress=not in_place)
    new = motion.with_channels(rotations, locations, scales, frame_start=bounds[0])
    return RetimeResult(new, bounds, float(period), times, np.diff(c))
