"""Right-foot *initial contact* (heel strike) detection from foot trajectories.

A contact is the first frame of a stance phase that follows a swing: the lower of the
foot's two contact points (ankle/heel and toe) has come down to its floor level and
stopped moving. Thresholds are relative to the leg's length and to the clip's own swing
speed, and the floor is tracked locally, so one setting fits slow, brisk, backward,
side-stepping, uneven-terrain and dance clips without per-clip tuning. A pivoting step
(heel or toe turning on the spot) or a toe-only step counts, because only one of the
two points has to be planted.
"""
import numpy as np

from .errors import DeftNetError

HEIGHT_TOLERANCE = 0.06      # fraction of leg length above the local floor
SPEED_FRACTION = 0.22        # fraction of the clip's swing speed that counts as "stopped"
MIN_STANCE_S = 0.06          # shortest stance that counts
MIN_SWING_S = 0.12           # shortest swing between two contacts
MIN_SWING_TRAVEL = 0.12      # fraction of leg length the foot must travel during a swing
FLOOR_WINDOW_S = 1.2         # window of the rolling floor estimate


class ContactError(DeftNetError, ValueError):
    """Contacts that cannot be used (too few, out of order, outside the action)."""


def _smooth(x, half_width):
    """Centred moving average over 2*half_width+1 samples."""
    if half_width < 1:
        return x
    width = 2 * half_width + 1
    xp = np.pad(x, ((half_width, half_width), (0, 0)), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(xp, width, axis=0)
    return windows.mean(axis=-1)


def _rolling_min(x, width):
    pad = width // 2
    xp = np.pad(x, (pad, pad), mode="edge")
    windows = np.lib.stride_tricks.sliding_window_view(xp, 2 * pad + 1)
    return windows.min(axis=1)


def _runs(mask):
    """(start, end) index pairs, end exclusive, of the True runs of ``mask``."""
    edges = np.diff(np.concatenate(([0], mask.astype(np.int8), [0])))
    return np.flatnonzero(edges == 1), np.flatnonzero(edges == -1)


def _point_state(points, fps, up, leg_length):
    height = points @ up
    floor = _rolling_min(height, max(3, int(round(FLOOR_WINDOW_S * fps))))
    # forward difference: at a heel strike the foot has arrived and does not move on
    step = np.diff(points, axis=0, append=points[-1:])
    return height - floor, np.linalg.norm(step, axis=1) * fps / leg_length


def detect_contacts(foot, toe=None, fps=30.0, up=(0.0, 0.0, 1.0), leg_length=None):
    """Sample indices of right-foot initial contacts.

    foot, toe: (F, 3) positions of the ankle/heel and the toe (toe optional);
    fps: samples per second; up: the up direction in the positions' space;
    leg_length: hip-to-ankle length in the same units (estimated when None).
    """
    foot = np.asarray(foot, dtype=np.float64)
    if foot.ndim != 2 or foot.shape[1] != 3 or len(foot) < 3:
        raise ContactError("need a (frames, 3) foot trajectory of at least 3 frames")
    up = np.asarray(up, dtype=np.float64)
    up = up / np.linalg.norm(up)
    points = [foot] if toe is None else [foot, np.asarray(toe, dtype=np.float64)]
    if leg_length is None:
        leg_length = max(float(np.ptp(foot @ up)) * 4.0, 1e-6)
    points = [_smooth(p, int(round(0.025 * fps))) for p in points]
    states = [_point_state(p, fps, up, leg_length) for p in points]
    heights = np.stack([s[0] for s in states])
    speeds = np.stack([s[1] for s in states])
    swing_speed = np.percentile(speeds.min(axis=0), 95)
    planted = (heights < HEIGHT_TOLERANCE * leg_length) & (speeds < SPEED_FRACTION * swing_speed)
    stance = planted.any(axis=0)
    starts, ends = _runs(stance)
    # a stance counts only after a real swing: long enough and with the foot travelling
    min_swing = max(1, int(round(MIN_SWING_S * fps)))
    travel = np.concatenate(([0.0], np.cumsum(np.linalg.norm(np.diff(points[0], axis=0), axis=1))))
    min_stance = max(1, int(round(MIN_STANCE_S * fps)))
    contacts, swing_from = [], 0
    for start, end in zip(starts, ends):
        moved = travel[start] - travel[swing_from]
        swung = start - swing_from >= min_swing and moved >= MIN_SWING_TRAVEL * leg_length
        if swung and end - start >= min_stance:
            contacts.append(start)
            swing_from = end - 1
        elif not swung:              # a flicker inside a stance: the stance goes on
            swing_from = end - 1
        # (a swing that only scuffs the floor goes on as a swing)
    return np.array(contacts, dtype=np.int64)


def validate_contacts(contacts, first_frame, last_frame):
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
