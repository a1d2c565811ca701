"""The 22-joint Human3.6M representation the paper's models see (method.md A.5, D.1).

Of the 32 forward-kinematics joints, the model reads and predicts 22 (:data:`USED`, the
order of ``dim_used``); the other ten are fixed once the root is zeroed (:data:`FIXED`) or
coincide with a partner through a zero-length bone (:data:`DUPLICATES`, joint -> partner).
:func:`rebuild32` places 22 predicted joints into the 32-joint skeleton the metric uses.
"""
import numpy as np
from numpy.typing import ArrayLike

SKELETON = "h36m22"
USED = (2, 3, 4, 5, 7, 8, 9, 10, 12, 13, 14, 15, 17, 18, 19, 21, 22, 25, 26, 27, 29, 30)
JOINTS = ("RightLeg", "RightFoot", "RightToeBase", "RightToeEnd", "LeftLeg", "LeftFoot",
          "LeftToeBase", "LeftToeEnd", "Spine1", "Neck", "Head", "HeadEnd", "LeftArm",
          "LeftForeArm", "LeftHand", "LeftThumbEnd", "LeftWristEnd", "RightArm",
          "RightForeArm", "RightHand", "RightThumbEnd", "RightWristEnd")
FIXED = (0, 1, 6, 11)
DUPLICATES = {16: 13, 20: 19, 23: 22, 24: 13, 28: 27, 31: 30}


def joints22(positions32: ArrayLike) -> np.ndarray:
    """(..., 32, 3) -> (..., 22, 3): the model's joints."""
    return np.asarray(positions32)[..., list(USED), :]


def rebuild32(pred22: ArrayLike, gt32: ArrayLike) -> np.ndarray:
    """(..., 32, 3): ``gt32`` with the 22 predicted joints written and duplicates copied."""
    out = np.array(gt32, dtype=np.float64)
    out[..., list(USED), :] = pred22
    for dup, src in DUPLICATES.items():
        out[..., dup, :] = out[..., src, :]
    return out


def weights32() -> np.ndarray:
    """(22,) weight of each model joint in the 32-joint mean: (1 + its duplicates) / 32.

    Fixed joints come from ground truth and add no error, so the 32-joint metric of a
    22-joint prediction is the mean of its 22 joint errors with these weights (summed).
    """
    w = np.ones(len(USED))
    for src in DUPLICATES.values():
        w[USED.index(src)] += 1
    return w / 32.0
