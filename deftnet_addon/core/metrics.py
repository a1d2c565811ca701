"""Per-frame MPJPE, and the paper's 32-joint Human3.6M variant (method.md D.1)."""
import numpy as np
from numpy.typing import ArrayLike

from .h36m_layout import rebuild32


def mpjpe_per_frame(pred: ArrayLike, target: ArrayLike) -> np.ndarray:
    """Mean per-joint position error per future frame.

    pred, target: (W, T, J, 3) (any unit; mm in this project). Returns (T,): for each
    frame the mean over windows and joints of the Euclidean joint error.
    """
    pred = np.asarray(pred, dtype=np.float64)
    target = np.asarray(target, dtype=np.float64)
    if pred.shape != target.shape:
        raise ValueError(f"shape mismatch {pred.shape} vs {target.shape}")
    return np.linalg.norm(pred - target, axis=-1).mean(axis=(0, 2))


def mpjpe_per_window(pred: ArrayLike, target: ArrayLike) -> np.ndarray:
    """(W, T): per-window, per-frame MPJPE (mean over joints)."""
    return np.linalg.norm(np.asarray(pred, np.float64) - np.asarray(target, np.float64),
                          axis=-1).mean(axis=-1)


def mpjpe32_per_window(pred22: ArrayLike, gt32: ArrayLike) -> np.ndarray:
    """(W, T): the paper's metric of 22-joint predictions (W, T, 22, 3) against the 32 FK
    joints (W, T, 32, 3): fixed joints from ground truth, duplicates copied from their
    predicted partners, mean over all 32 joints."""
    return mpjpe_per_window(rebuild32(pred22, gt32), gt32)
