"""The calibrated pose blend: a forecast's pose mixed with the last pose and the last cycle's.

A network rolled forward past its own 10 frames drifts; the last observed pose and, for
rhythmic motion, the pose one gait cycle before each future frame are forecasts of their own
(zero velocity and "the last cycle repeats"). Per future frame t the root-relative pose
(each joint minus the hips) becomes

    z + a_t (m_t - z) + b_t (r_t - z)

with m the model's pose, z the last observed pose and r the observed pose one cycle before
frame t (the cycle wrapped as often as needed to stay in the history). The hips trajectory
stays the model's, and every bone keeps the performer's length (the blend only turns bones).
The weights (a, b) are least-squares fits on the validation part (``scripts/training/
fit_pose_blend.py``). A model with a period (DeFT-Net's dual window) has one row of weights
per band of :func:`periodicity` over the performer's leg length (how closely the last cycle
repeated the one before it, in the body's own units, so that a larger body is not judged less
periodic); a model without one (HistRep) has one row and no ``b``.
"""
import numpy as np
from numpy.typing import ArrayLike

from .body import leg_length, with_bone_lengths

PERIODICITY_FRAMES = 10
"""Observed frames whose pose is compared with the pose one cycle before (:func:`periodicity`)."""


def periodicity(history: ArrayLike, cycle: ArrayLike) -> np.ndarray:
    """(B,) mm: mean root-relative distance of the last :data:`PERIODICITY_FRAMES` poses of
    ``history`` (B, H, J, 3) from the poses ``cycle`` (B,) frames before them; infinite
    where the history is too short or the cycle is not a positive whole number of frames."""
    h = np.asarray(history, dtype=np.float64)
    b, n = h.shape[:2]
    cycle = np.broadcast_to(np.asarray(cycle, dtype=np.int64), (b,))
    ok = (cycle > 0) & (cycle + PERIODICITY_FRAMES <= n)
    now = n - 1 - np.arange(PERIODICITY_FRAMES)[None, :]                    # (1, K)
    before = np.clip(now - cycle[:, None], 0, n - 1)                        # (B, K)
    rows = np.arange(b)[:, None]
    a, c = h[rows, now], h[rows, before]
    d = np.linalg.norm((a - a[:, :, :1]) - (c - c[:, :, :1]), axis=-1).mean(axis=(1, 2))
    return np.where(ok, d, np.inf)


def previous_cycle(history: ArrayLike, cycle: ArrayLike, frames: int) -> np.ndarray:
    """(B, frames, J, 3): for future frame t = 1..frames, the observed pose ``cycle`` frames
    before it, stepped back a cycle at a time until it lies in ``history`` (B, H, J, 3)."""
    h = np.asarray(history, dtype=np.float64)
    b, n = h.shape[:2]
    cycle = np.maximum(np.broadcast_to(np.asarray(cycle, dtype=np.int64), (b,)), 1)[:, None]
    t = np.arange(1, frames + 1)[None, :]
    idx = n - 1 + t - cycle * -(-t // cycle)                                # ceil(t / cycle)
    return h[np.arange(b)[:, None], np.clip(idx, 0, n - 1)]


def periodicity_band(history: ArrayLike, cycle: ArrayLike, bones: ArrayLike,
                     bands_leg) -> np.ndarray:
    """Band index (B,) of each window's :func:`periodicity` over the leg length of ``bones``
    (B, J) or (J,): 0 below ``bands_leg[0]``, ..., ``len(bands_leg)`` at or above the last
    edge or without a cycle."""
    score = periodicity(history, cycle) / np.maximum(leg_length(bones), 1e-6)
    return np.searchsorted(np.asarray(bands_leg, dtype=np.float64), score, side="right")


def _per_frame(rows, frames):
    """(bands, frames) weights from rows of any length: the last weight carries on."""
    w = np.asarray(rows, dtype=np.float64)
    w = w.reshape(-1, w.shape[-1])
    if w.shape[1] >= frames:
        return w[:, :frames]
    return np.concatenate((w, np.repeat(w[:, -1:], frames - w.shape[1], axis=1)), axis=1)


def prepared(weights: dict) -> dict:
    """``weights`` (a model's ``pose_blend`` entry) checked (:func:`check_weights`), its
    numbers as arrays: what a predictor keeps, so no forecast converts them again."""
    check_weights(weights)
    return {k: (np.asarray(v, dtype=np.float64) if k in ("model", "previous_cycle", "bands_leg")
                else v) for k, v in weights.items()}


def check_weights(weights: dict) -> None:
    """Raise ValueError unless ``weights`` (a model's ``pose_blend`` entry) is usable."""
    a = np.asarray(weights.get("model", ()), dtype=np.float64)
    bands = list(weights.get("bands_leg", ()))
    rows = len(bands) + 1
    if a.ndim not in (1, 2) or a.size == 0 or not np.isfinite(a).all():
        raise ValueError("pose_blend.model must be finite weights per frame")
    if (a.ndim == 1 and rows != 1) or (a.ndim == 2 and a.shape[0] != rows):
        raise ValueError(f"pose_blend.model needs {rows} rows of weights for {len(bands)} band edges")
    if np.any(np.diff(bands) <= 0):
        raise ValueError("pose_blend.bands_leg must increase")
    if "previous_cycle" in weights:
        b = np.asarray(weights["previous_cycle"], dtype=np.float64)
        if b.shape != a.shape or not np.isfinite(b).all():
            raise ValueError("pose_blend.previous_cycle must match pose_blend.model's shape")
    elif bands:
        raise ValueError("pose_blend.bands_leg needs previous_cycle weights")


def blend_pose(forecast: ArrayLike, history: ArrayLike, weights: dict, bones: ArrayLike,
               cycle: ArrayLike | None = None) -> np.ndarray:
    """The forecast (B, T, J, 3) with its root-relative pose blended (see the module).

    history (B, H, J, 3): the observed poses the forecast continues (same frame and units);
    weights: a model's ``pose_blend`` entry (``model``, optional ``previous_cycle`` and
    ``bands_leg``); bones (B, J) or (J,): the performer's bone lengths (every output bone
    gets its length; the leg sets the periodicity's scale); cycle (B,) frames: the gait cycle
    (needed for ``previous_cycle`` weights).
    """
    check_weights(weights)
    f = np.asarray(forecast, dtype=np.float64)
    h = np.asarray(history, dtype=np.float64)
    b, t = f.shape[:2]
    a = _per_frame(weights["model"], t)                                     # (bands, T)
    rel = lambda x: x - x[:, :, :1]
    last = rel(h[:, -1:])                                                   # (B, 1, J, 3)
    pose = np.repeat(last, t, axis=1)                                       # (B, T, J, 3)
    if "previous_cycle" in weights:
        if cycle is None:
            raise ValueError("pose_blend.previous_cycle needs the gait cycle")
        band = periodicity_band(h, cycle, bones, weights.get("bands_leg", ()))
        r = _per_frame(weights["previous_cycle"], t)
        pose = pose + r[band][:, :, None, None] * (rel(previous_cycle(h, cycle, t)) - last)
    else:
        band = np.zeros(b, dtype=np.int64)
    pose = pose + a[band][:, :, None, None] * (rel(f) - last)
    return with_bone_lengths(pose + f[:, :, :1], bones)
