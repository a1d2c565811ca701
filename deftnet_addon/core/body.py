"""Body-invariant model space: any performer's canonical joints on one canonical body and back.

A forecast must not depend on who performs or on how long a rig makes its bones. Before the
model, every bone of a window (joint minus its parent, :data:`~.skeleton.CANONICAL_PARENTS`)
keeps its direction and gets the canonical length, rebuilt outwards from the hips, and the
hips trajectory is scaled by canonical leg / performer's leg (a longer leg takes longer
steps). After the model the inverse puts the performer's own lengths back, so predicted
poses have exactly the performer's bones. The performer's lengths are the medians over the
observed history; the canonical ones live in ``models.json`` (``body.canonical_bone_mm``).
"""
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .skeleton import CANONICAL_JOINTS, CANONICAL_PARENTS

_J = {name: i for i, name in enumerate(CANONICAL_JOINTS)}
LEG_JOINTS = tuple(_J[n] for n in ("hip_l", "knee_l", "ankle_l", "hip_r", "knee_r", "ankle_r"))
"""Joints whose bones (to their parents) make up the legs: hips -> hip -> knee -> ankle."""


_PARENT_INDEX = np.maximum(np.asarray(CANONICAL_PARENTS), 0)      # the root: itself


def bone_vectors(positions: ArrayLike) -> np.ndarray:
    """Each joint minus its parent (..., J, 3); the root's row is zero."""
    p = np.asarray(positions, dtype=np.float64)
    return p - p[..., _PARENT_INDEX, :]


def bone_lengths(positions: ArrayLike) -> np.ndarray:
    """Median bone lengths (..., J) over the frames of positions (..., F, J, 3)."""
    return np.median(np.linalg.norm(bone_vectors(positions), axis=-1), axis=-2)


def leg_length(lengths: ArrayLike) -> np.ndarray:
    """Mean of the two legs' lengths (hips -> hip -> knee -> ankle) from bone lengths (..., J)."""
    return np.asarray(lengths, dtype=np.float64)[..., list(LEG_JOINTS)].sum(axis=-1) / 2.0


def _ancestor_matrix(parents):
    """(J, J) with 1 where joint k's bone lies on the path from the root to joint j."""
    a = np.zeros((len(parents), len(parents)))
    for j in range(len(parents)):
        k = j
        while parents[k] >= 0:
            a[j, k] = 1.0
            k = parents[k]
    return a


_ANCESTORS = _ancestor_matrix(CANONICAL_PARENTS)


def with_bone_lengths(positions: ArrayLike, lengths: ArrayLike, root_scale: ArrayLike = 1.0,
                      origin: ArrayLike | None = None) -> np.ndarray:
    """Positions (..., F, J, 3) rebuilt with bone ``lengths`` (..., J), directions kept.

    The root (hips) moves ``root_scale`` (...) times as far from ``origin`` (..., 3; default
    zero: the model frame's origin, the last observed hips). A bone of zero length keeps
    zero length. Every joint is the root plus the bones on its path (one matrix product).
    """
    p = np.asarray(positions, dtype=np.float64)
    lengths = np.asarray(lengths, dtype=np.float64)[..., None, :, None]      # (..., 1, J, 1)
    scale = np.asarray(root_scale, dtype=np.float64)[..., None, None]       # (..., 1, 1)
    o = (np.zeros(3) if origin is None else np.asarray(origin, np.float64))[..., None, :]
    v = bone_vectors(p)
    unit = v / np.maximum(np.sqrt((v * v).sum(axis=-1, keepdims=True)), 1e-9)
    root = o + scale * (p[..., 0, :] - o)                                    # (..., F, 3)
    return root[..., None, :] + _ANCESTORS @ (unit * lengths)


@dataclass
class BodyNorm:
    """The map of a batch of windows between performer bodies and the canonical body.

    lengths (B, J): each window's performer bone lengths; canonical (J,); scale (B,):
    canonical leg / performer leg, applied to the hips trajectory.
    """
    lengths: np.ndarray
    canonical: np.ndarray
    scale: np.ndarray

    def to_canonical(self, points: ArrayLike) -> np.ndarray:
        """Model-space positions (B, F, J, 3) of the performers -> the canonical body."""
        return with_bone_lengths(points, np.broadcast_to(self.canonical, self.lengths.shape),
                                 self.scale)

    def from_canonical(self, points: ArrayLike) -> np.ndarray:
        """Model-space positions (B, F, J, 3) on the canonical body -> each performer's."""
        return with_bone_lengths(points, self.lengths, 1.0 / self.scale)


def body_norm(history: ArrayLike, canonical: ArrayLike,
              lengths: ArrayLike | None = None) -> BodyNorm:
    """The :class:`BodyNorm` of histories (B, H, J, 3); the performers' bone ``lengths``
    (B, J) or (J,) are the medians over the histories' frames unless given (e.g. measured
    on the source frames before resampling, which shortens bones between samples)."""
    history = np.asarray(history, dtype=np.float64)
    lengths = (bone_lengths(history) if lengths is None else
               np.broadcast_to(np.asarray(lengths, np.float64),
                               history.shape[:1] + history.shape[2:3]).copy())
    canonical = np.asarray(canonical, dtype=np.float64)
    if canonical.shape != lengths.shape[-1:]:
        raise ValueError(f"canonical bone lengths must be ({lengths.shape[-1]},), "
                         f"got {canonical.shape}")
    leg = leg_length(lengths)
    scale = np.divide(leg_length(canonical), leg, out=np.ones_like(leg), where=leg > 1e-6)
    return BodyNorm(lengths, canonical, scale)
