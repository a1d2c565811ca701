"""Gait period from contacts, or estimated from the motion when there are none."""
import numpy as np
from numpy.typing import ArrayLike

from .skeleton import CANONICAL_JOINTS

_J = {name: i for i, name in enumerate(CANONICAL_JOINTS)}


def period_from_contacts(contacts: ArrayLike, fps: float,
                         dst_fps: float | None = None) -> float | None:
    """Median contact-to-contact interval in frames at ``dst_fps`` (default ``fps``).

    ``contacts``: sorted sample indices (or frame numbers) at ``fps``. Returns None when
    fewer than two contacts are given.
    """
    c = np.unique(np.asarray(contacts, dtype=np.float64))
    if c.size < 2:
        return None
    return float(np.median(np.diff(c))) * (dst_fps or fps) / fps


def estimate_period(positions: ArrayLike, fps: float, min_s: float = 0.6,
                    max_s: float = 2.0) -> tuple[float | None, float]:
    """Estimate the gait cycle of Y-up positions (F, 19, 3) sampled at ``fps``.

    Autocorrelation of the hips-relative ankle, knee and wrist trajectories (mean removed);
    the lag with the highest normalised autocorrelation between ``min_s`` and ``max_s``
    seconds, refined by a parabola. Returns ``(period_frames, score)``, score in [-1, 1]
    (how periodic the motion looks), or ``(None, 0.0)`` if the motion is too short.
    """
    p = np.asarray(positions, dtype=np.float64)
    parts = [_J[n] for n in ("ankle_l", "ankle_r", "knee_l", "knee_r", "wrist_l", "wrist_r")]
    x = (p[:, parts] - p[:, _J["hips"]][:, None]).reshape(len(p), -1)
    x = x - x.mean(axis=0)
    lo = max(2, int(np.floor(min_s * fps)))
    hi = int(np.ceil(max_s * fps))
    hi = min(hi, len(x) - max(lo, len(x) // 3))
    if hi <= lo + 1:
        return None, 0.0
    lags = np.arange(lo - 1, hi + 2)
    scores = np.empty(len(lags))
    for n, lag in enumerate(lags):        # ~50 lags, each vectorised over frames
        a, b = x[:-lag], x[lag:]
        scores[n] = np.sum(a * b) / (np.sqrt(np.sum(a * a) * np.sum(b * b)) + 1e-12)
    inner = scores[1:-1]
    k = int(np.argmax(inner)) + 1
    y0, y1, y2 = scores[k - 1], scores[k], scores[k + 1]
    denom = y0 - 2 * y1 + y2
    frac = 0.5 * (y0 - y2) / denom if abs(denom) > 1e-12 else 0.0
    return float(lags[k] + np.clip(frac, -0.5, 0.5)), float(y1)
