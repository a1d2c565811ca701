"""Foot *initial contacts* (heel strikes) from foot trajectories, timed on the loading instant.

A stance is found first: the lower of the foot's two contact points (ankle/heel and toe) is
down at its local floor level and does not move *relative to the ground under it*. The ground
velocity is estimated from the foot itself (its velocity while flat and steady), so a
treadmill clip or an in-place loop, where the stance foot slides backward with the belt, is
seen like an overground one. A stance counts only after a real swing (long enough, the foot
travelling over the ground and lifting), so shuffles inside a stance do not double it.

The contact is then placed on the loading instant rather than on a speed threshold crossed
on the way down: around the stance start, each point's height comes down to a minimum where
its vertical descent ends; the contact is the earliest point's arrival there (near the
minimum and coming down no further). A heel strike lands on the heel, a toe-first step (running,
dance) on the toe. Thresholds are relative to the leg's length and to the clip's own swing
speed, so one setting fits slow, brisk, running, backward, sideways and dance clips.

Every contact has a confidence in [0, 1]: high when the swing before it lifted and travelled
clearly, the landing agrees with the stance start and the step keeps its neighbours' rhythm.
"""
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .errors import DeftNetError

HEIGHT_TOLERANCE = 0.06      # fraction of leg length above the local floor
SPEED_FRACTION = 0.22        # fraction of the clip's swing speed that counts as "stopped"
MIN_STANCE_S = 0.06          # shortest stance that counts
MIN_SWING_S = 0.12           # shortest swing between two contacts
MIN_SWING_TRAVEL = 0.12      # fraction of leg length the foot must travel during a swing
MIN_SWING_LIFT = 0.03        # fraction of leg length a point of the foot must rise in a swing
FLOOR_WINDOW_S = 1.2         # window of the rolling floor estimate
BELT_WINDOW_S = 1.0          # window of the rolling ground-velocity estimate
BELT_SAMPLES = 15            # flat samples per window that the estimate uses
STEADY_FRACTION = 0.15       # fraction of the clip's high accelerations that counts as steady
EDGE_FRAMES = 2              # frames a contact needs before/after it at the clip's edges
APPROACH_FRACTION = 0.5      # the landing search starts where speed falls under this * swing
LANDING_SEARCH_S = 0.25      # how far past the stance start the landing may lie
ARRIVAL_TOLERANCE = 0.002    # fraction of leg length above the landing minimum that is "down"
LANDED_TOLERANCE = 0.005     # fraction of leg length above the landing minimum: nearly down
SETTLE_S = 0.04              # a landed point comes down no more than ARRIVAL_TOLERANCE in this
DOUBTFUL_BELOW = 0.5         # contacts with a lower confidence are worth a look
MIN_DESCENT = 0.01           # fraction of leg length a point must come down to land
SMOOTH_S = 0.025             # half-width of the smoothing of the stance signals
LANDING_SMOOTH_S = 0.008     # half-width of the light smoothing of the landing heights


class ContactError(DeftNetError, ValueError):
    """Contacts that cannot be used (too few, out of order, outside the action)."""


@dataclass(frozen=True)
class Contacts:
    """Initial contacts of one foot: sample indices and a confidence in [0, 1] for each."""
    frames: np.ndarray
    confidence: np.ndarray


def _smooth(x, half_width):
    """Centred moving average over 2*half_width+1 samples."""
    if half_width < 1:
        return x
    width = 2 * half_width + 1
    xp = np.pad(x, ((half_width, half_width), (0, 0)), mode="edge")
    total = np.concatenate((np.zeros((1, x.shape[1])), np.cumsum(xp, axis=0)))
    return (total[width:] - total[:-width]) / width


def _rolling(x, width, reduce, mode="edge"):
    """``reduce`` (np.min, np.median, ...) over a centred window of ``width`` samples,
    ``x`` padded by ``np.pad``'s ``mode`` at the ends."""
    pad = min(width // 2, len(x) - 1) if mode == "reflect" else width // 2
    xp = np.pad(x, (pad, pad), mode=mode)
    return reduce(np.lib.stride_tricks.sliding_window_view(xp, 2 * pad + 1), axis=1)


def _runs(mask):
    """(start, end) index pairs, end exclusive, of the True runs of ``mask``."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _heights(points, fps, up):
    """Height of each point above its rolling local floor, (P, F)."""
    height = np.stack([p @ up for p in points])
    width = max(3, int(round(FLOOR_WINDOW_S * fps)))
    return height - np.stack([_rolling(h, width, np.min) for h in height])


def _ground_velocity(velocity, flat, fps):
    """Horizontal velocity (F, 3) of the ground under the foot, from its flat frames.

    velocity: (F, 3) horizontal foot velocity; flat: frames where the whole foot is down
    and keeps its velocity.
    Zero for an overground clip, the belt's velocity on a treadmill or an in-place loop.
    """
    idx = np.flatnonzero(flat)
    if len(idx) < 3:
        return np.zeros_like(velocity)
    width = min(len(idx), max(3, int(round(BELT_WINDOW_S * fps))))
    thin = max(1, width // BELT_SAMPLES)           # a median of ~BELT_SAMPLES is enough
    idx, width = idx[::thin], max(1, width // thin)
    width -= 1 - width % 2
    steady = np.stack([_rolling(velocity[idx, k], width, np.median, "reflect")
                       for k in range(3)], 1)
    frames = np.arange(len(velocity))
    return np.stack([np.interp(frames, idx, steady[:, k]) for k in range(3)], 1)


def _speeds(points, heights, fps, up, leg_length):
    """Per-point speed relative to the ground under the foot, (P, F), in leg lengths/s."""
    # forward difference: at a heel strike the foot has arrived and does not move on
    velocity = np.stack([np.diff(p, axis=0) * fps for p in points])
    velocity = np.concatenate((velocity, velocity[:, -1:]), axis=1)
    horizontal = velocity.mean(axis=0)
    horizontal = horizontal - np.outer(horizontal @ up, up)
    accel = np.linalg.norm(np.diff(velocity, axis=1, append=velocity[:, -1:]), axis=2).max(axis=0)
    flat = ((heights < HEIGHT_TOLERANCE * leg_length).all(axis=0)
            & (accel < STEADY_FRACTION * np.percentile(accel, 95)))
    ground = _ground_velocity(horizontal, flat, fps)
    return np.linalg.norm(velocity - ground[None], axis=2) / leg_length


def _stances(planted, travel, lift, fps, leg_length):
    """(start, end, swing_from, at_edge) of the stances that follow a real swing (long
    enough, travelling over the ground, lifting the foot), end exclusive.

    A stance at the clip's start (``at_edge``) counts when ``EDGE_FRAMES`` frames come before
    it (its landing must be seen, see :func:`find_contacts`); one at the clip's end when
    ``EDGE_FRAMES`` frames of it are seen.
    """
    starts, ends = _runs(planted)
    min_swing = max(1, int(round(MIN_SWING_S * fps)))
    min_stance = max(1, int(round(MIN_STANCE_S * fps)))
    found, swing_from = [], None
    for start, end in zip(starts, ends):
        frm = 0 if swing_from is None else swing_from
        lifted = lift[frm:start + 1].max() >= MIN_SWING_LIFT * leg_length
        moved = travel[start] - travel[frm]
        if swing_from is None:            # the clip opens mid-swing or mid-stance
            swung = start >= EDGE_FRAMES and moved >= 0.5 * MIN_SWING_TRAVEL * leg_length
        else:
            swung = start - frm >= min_swing and moved >= MIN_SWING_TRAVEL * leg_length
        swung = swung and lifted
        long_enough = end - start >= (EDGE_FRAMES if end == len(planted) else min_stance)
        if swung and long_enough:
            found.append((start, end, frm, swing_from is None))
            swing_from = end - 1
        elif not swung:              # a flicker inside a stance: the stance goes on
            swing_from = end - 1
        # (a swing that only scuffs the floor goes on as a swing)
    return found


def _landing(height, settled, speed, start, swing_speed, fps, leg_length):
    """Sample where one point arrives near the stance start ``start``: its descent ends.

    height, settled, speed: (F,) of the point, ``settled`` the lowest height it still reaches
    within ``SETTLE_S``. The search runs from where the point's speed falls under
    ``APPROACH_FRACTION`` of the swing speed to ``LANDING_SEARCH_S`` past ``start``; the
    arrival is the first sample near the lowest one (``LANDED_TOLERANCE``) after which the
    point comes down no more than ``ARRIVAL_TOLERANCE``. None when the point was already
    down (it did not come down by ``MIN_DESCENT`` in the ``LANDING_SEARCH_S`` before).
    """
    reach = int(round(LANDING_SEARCH_S * fps))
    lo = max(0, start - reach)
    fast = np.flatnonzero(speed[lo:start + 1] >= APPROACH_FRACTION * swing_speed)
    a = lo + (fast[-1] if len(fast) else 0)
    b = min(len(height), start + reach + 1)
    window = height[a:b]
    lowest = window.min()
    down = ((window <= lowest + LANDED_TOLERANCE * leg_length)
            & (window - settled[a:b] <= ARRIVAL_TOLERANCE * leg_length))
    arrived = a + int(np.argmax(down) if down.any() else np.argmin(window))
    if height[lo:arrived + 1].max() - lowest < MIN_DESCENT * leg_length:
        return None
    return arrived


def _arrival(heights, settled, speeds, start, swing_speed, fps, leg_length):
    """The contact of the stance starting at ``start``: the earliest point's landing (None
    when no point was seen coming down)."""
    landed = [_landing(h, low, s, start, swing_speed, fps, leg_length)
              for h, low, s in zip(heights, settled, speeds)]
    landed = [t for t in landed if t is not None]
    return min(landed) if landed else None


def _confidence(contacts, stances, lift, travel, fps, leg_length):
    """Confidence in [0, 1] of each contact: its weakest cue times its rhythm.

    Cues: the swing before it lifted the foot and travelled clearly (twice and three times
    the least that counts), and the landing agrees with the stance start; rhythm: the
    intervals to its neighbours match the median one.
    """
    n = len(contacts)
    if n == 0:
        return np.zeros(0)
    starts = np.array([s for s, _, _, _ in stances])
    swing_from = np.array([f for _, _, f, _ in stances])
    peak = np.array([lift[f:s + 1].max() for s, _, f, _ in stances])
    lifted = peak / (2 * MIN_SWING_LIFT * leg_length)
    swing = (travel[starts] - travel[swing_from]) / (3 * MIN_SWING_TRAVEL * leg_length)
    agree = 1.0 - np.abs(contacts - starts) / (LANDING_SEARCH_S * fps)
    cues = np.clip(np.stack([lifted, swing, agree]), 0.0, 1.0).min(axis=0)
    if n < 3:
        return cues
    gaps = np.diff(contacts).astype(np.float64)
    ratio = np.abs(np.log(gaps / np.median(gaps)))
    worst = np.maximum(np.concatenate(([ratio[0]], ratio)), np.concatenate((ratio, [ratio[-1]])))
    return cues * np.clip(1.0 - worst / np.log(2.0), 0.0, 1.0)


def find_contacts(foot: ArrayLike, toe: ArrayLike | None = None, fps: float = 30.0,
                  up: ArrayLike = (0.0, 0.0, 1.0), leg_length: float | None = None) -> Contacts:
    """Initial contacts of one foot with a confidence each (:class:`Contacts`).

    foot, toe: (F, 3) positions of the ankle/heel and the toe (toe optional);
    fps: samples per second; up: the up direction in the positions' space;
    leg_length: hip-to-ankle length in the same units (estimated when None).
    """
    foot = np.asarray(foot, dtype=np.float64)
    if foot.ndim != 2 or foot.shape[1] != 3 or len(foot) < 3:
        raise ContactError("need a (frames, 3) foot trajectory of at least 3 frames")
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    if leg_length is None:
        leg_length = max(float(np.ptp(foot @ up)) * 4.0, 1e-6)
    if toe is None:
        points = [foot]
    else:
        toe = np.asarray(toe, dtype=np.float64)
        points = [foot, toe]
    fine = _heights([_smooth(p, int(round(LANDING_SMOOTH_S * fps))) for p in points], fps, up)
    points = [_smooth(p, int(round(SMOOTH_S * fps))) for p in points]
    heights = _heights(points, fps, up)
    speeds = _speeds(points, heights, fps, up, leg_length)
    swing_speed = np.percentile(speeds.min(axis=0), 95)
    planted = (heights < HEIGHT_TOLERANCE * leg_length) & (speeds < SPEED_FRACTION * swing_speed)
    # distance travelled over the ground (not with the belt), in the positions' unit
    travel = np.concatenate(([0.0], np.cumsum(speeds[0][:-1]) * leg_length / fps))
    lift = heights.max(axis=0)
    stances = _stances(planted.any(axis=0), travel, lift, fps, leg_length)
    ahead = max(1, int(round(SETTLE_S * fps)))
    settled = np.stack([np.lib.stride_tricks.sliding_window_view(
        np.pad(h, (0, ahead), mode="edge"), ahead + 1).min(axis=1) for h in fine])
    arrivals = [_arrival(fine, settled, speeds, start, swing_speed, fps, leg_length)
                for start, _, _, _ in stances]
    # a stance at the clip's start counts only when its landing is seen
    kept = [(st, st[0] if t is None else t) for st, t in zip(stances, arrivals)
            if t is not None or not st[3]]
    stances = [st for st, _ in kept]
    frames = np.array([t for _, t in kept], dtype=np.int64)
    # a landing never goes back past the contact before it
    keep = frames > np.maximum.accumulate(np.concatenate(([-1], frames[:-1])))
    frames, stances = frames[keep], [s for s, k in zip(stances, keep) if k]
    confidence = _confidence(frames, stances, lift, travel, fps, leg_length)
    return Contacts(frames, confidence)


def detect_contacts(foot: ArrayLike, toe: ArrayLike | None = None, fps: float = 30.0,
                    up: ArrayLike = (0.0, 0.0, 1.0),
                    leg_length: float | None = None) -> np.ndarray:
    """Sample indices of initial contacts (heel strikes) of one foot.

    foot, toe: (F, 3) positions of the ankle/heel and the toe (toe optional);
    fps: samples per second; up: the up direction in the positions' space;
    leg_length: hip-to-ankle length in the same units (estimated when None).
    """
    return find_contacts(foot, toe, fps, up, leg_length).frames


def validate_contacts(contacts: ArrayLike, first_frame: float, last_frame: float) -> np.ndarray:
    """Check that contacts are usable for retiming; return them as a float array."""
    c = np.asarray(contacts, dtype=np.float64)
    if len(c) < 2:
        raise ContactError(f"need at least two contacts to form a cycle, found {len(c)}")
    if np.any(np.diff(c) <= 0):
        raise ContactError("contacts must be strictly increasing (duplicates or out of order)")
    if c[0] < first_frame or c[-1] > last_frame:
        raise ContactError(f"contacts must lie inside the action's frames "
                           f"{first_frame:g}-{last_frame:g}")
    return c
