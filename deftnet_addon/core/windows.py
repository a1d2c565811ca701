"""Model inputs from a 25 fps joint-position history (the same code for training and the add-on).

A history is (B, H, J, 3) in Y-up millimetres at the model rate (see :mod:`.features`).
Every canonical-joint window is expressed in the model frame of its last pose; H3.6M
22-joint windows are used as they are (root zeroed, fixed heading: method.md A.3). HistRep reads the last N
poses; DeFT-Net's dual window (method.md C.4) stacks each of those poses with the pose
``shift`` frames earlier (``shift = round(cycles * period) + offset``), W1's channels first,
so it needs ``H >= N + shift``. The stacking happens here, outside the ONNX graph, and so
does a body-invariant model's move onto the canonical body (:mod:`.body`; the frame's
``body`` brings its output back to the performer's bone lengths).
"""
import numpy as np
from numpy.typing import ArrayLike

from .body import body_norm
from .features import ModelFrame, flatten, identity_frame, model_frame_from_yup
from .errors import DeftNetError


class HistoryError(DeftNetError, ValueError):
    """A history too short for the model (the message says how many frames it needs)."""


def required_history(n_input: int, shift: int | None = None) -> int:
    """Frames of 25 fps history a model needs (``shift`` None for HistRep)."""
    return int(n_input) + (0 if shift is None else int(shift))


def model_inputs(history: ArrayLike, n_input: int, shifts: ArrayLike | None = None,
                 up_axis: int = 1, unit_to_mm: float = 10.0,
                 reframe: bool = True,
                 canonical_bones: ArrayLike | None = None,
                 performer_bones: ArrayLike | None = None) -> tuple[np.ndarray, ModelFrame]:
    """Features (B, N, 3J or 6J) float32 and the windows' :class:`~.features.ModelFrame`.

    history: (B, H, J, 3) Y-up mm; shifts: None (HistRep) or int / (B,) ints (DeFT).
    ``up_axis``/``unit_to_mm`` are stored on the frame for the way back to the world;
    ``reframe`` False (H3.6M joints) keeps the identity frame. ``canonical_bones`` (J,) mm:
    a body-invariant model's bone lengths; the poses are moved onto them (the performer's
    lengths, ``performer_bones`` (B, J) or (J,) or else the medians over the whole history,
    are kept on ``frame.body``).
    """
    history = np.asarray(history, dtype=np.float64)
    if history.ndim != 4 or history.shape[-1] != 3:
        raise ValueError(f"history must be (batch, frames, joints, 3), got {history.shape}")
    b, h = history.shape[:2]
    if not np.isfinite(history).all():
        raise ValueError("history contains NaN or infinite joint positions")
    need = required_history(n_input, None if shifts is None else np.max(shifts))
    if h < need:
        raise HistoryError(f"history too short: the model needs {need} frames at the model "
                           f"rate, got {h}")
    body = None
    if canonical_bones is not None:
        # the whole history on the canonical body once, about the last hips (the model
        # frame's origin; the map commutes with the frame's rotation), so the heading
        # below is the canonical pose's as well
        body = body_norm(history, canonical_bones, performer_bones)
        hips = history[:, -1:, :1]
        history = body.to_canonical(history - hips) + hips
    frame = (model_frame_from_yup(history[:, -1], up_axis, unit_to_mm) if reframe
             else identity_frame(b, up_axis, unit_to_mm))
    frame.body = body
    w1 = frame.yup_to_model(history[:, h - n_input:])
    if shifts is None:
        return flatten(w1), frame
    shifts = np.broadcast_to(np.asarray(shifts, dtype=np.int64), (b,))
    idx = (h - n_input + np.arange(n_input))[None, :] - shifts[:, None]     # (B, N)
    w2 = frame.yup_to_model(history[np.arange(b)[:, None], idx])
    return np.concatenate((flatten(w1), flatten(w2)), axis=-1), frame
