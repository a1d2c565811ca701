"""The ``Motion`` container and numpy forward kinematics.

A Motion is an armature's animation sampled on a frame grid: local pose channels of
every bone (quaternion rotation, location, scale, in each bone's rest space, as Blender
stores them) plus the rest pose, so world-space joint positions for all frames come
from one vectorised pass over the bone hierarchy.
"""
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import ArrayLike

from . import quaternions as quat
from .errors import DeftNetError

MIN_FPS, MAX_FPS = 1.0, 1000.0      # frame rates a clip may have
MAX_FRAMES = 200_000                # samples one clip may have (28 min at 120 fps)
INFINITE = 1e30                     # a key this large is Blender's stored infinity (FLT_MAX)


class MotionError(DeftNetError, ValueError):
    """Motion that cannot be used: an absurd frame rate or length, NaN or infinite keys."""


def check_sampling(fps: float, num_frames: int, what: str = "the clip") -> None:
    """Raise MotionError unless ``fps`` and ``num_frames`` are within the supported bounds."""
    if not MIN_FPS <= fps <= MAX_FPS:
        raise MotionError(f"{what} has a frame rate of {fps:g} fps; "
                          f"{MIN_FPS:g}-{MAX_FPS:g} fps are supported")
    if num_frames > MAX_FRAMES:
        raise MotionError(f"{what} has {num_frames} frames; at most {MAX_FRAMES} are supported")


def check_finite(channels: dict[str, np.ndarray], bone_names: Sequence[str], frames: ArrayLike,
                 what: str = "the action") -> None:
    """Raise MotionError naming the first bone, its channel and frames whose values are NaN
    or infinite; ``channels`` maps a channel name to an (F, B, C) array. Magnitudes of
    1e30 and more count as infinite: Blender stores an infinite key as the largest float."""
    for channel, values in channels.items():
        bad = ~(np.abs(values) < INFINITE).all(axis=2)
        if bad.any():
            bone = int(np.flatnonzero(bad.any(axis=0))[0])
            at = np.asarray(frames)[bad[:, bone]]
            shown = ", ".join(f"{f:g}" for f in at[:5]) + (", ..." if len(at) > 5 else "")
            raise MotionError(f"{what} has NaN or infinite {channel} values on bone "
                              f"{bone_names[bone]!r} at frame(s) {shown}")


@dataclass
class Motion:
    """Per-frame local channels of an armature.

    fps: frames per second; frame_start: frame number of sample 0.
    bone_names (B), parents (B,) with -1 for roots, listed parents before children.
    rest (B, 4, 4): bone rest matrices in armature space (Blender ``Bone.matrix_local``).
    lengths (B,): rest bone lengths (tail = head + length along the bone's Y axis).
    rotations (F, B, 4) unit quaternions, locations (F, B, 3), scales (F, B, 3).
    """
    fps: float
    bone_names: list
    parents: np.ndarray
    rest: np.ndarray
    lengths: np.ndarray
    rotations: np.ndarray
    locations: np.ndarray
    scales: np.ndarray
    frame_start: float = 0.0
    connected: np.ndarray = field(default=None)

    def __post_init__(self):
        self.parents = np.asarray(self.parents, dtype=np.int64)
        if self.connected is None:
            self.connected = np.zeros(len(self.bone_names), dtype=bool)
        for b, p in enumerate(self.parents):
            if p >= b:
                raise ValueError("bones must be listed parents first")

    @property
    def num_frames(self) -> int:
        """Number of sampled frames."""
        return self.rotations.shape[0]

    @property
    def frames(self) -> np.ndarray:
        """Frame numbers of the samples."""
        return self.frame_start + np.arange(self.num_frames, dtype=np.float64)

    def bone_index(self, name: str) -> int:
        """Index of bone ``name``; raises KeyError with the name when absent."""
        try:
            return self.bone_names.index(name)
        except ValueError:
            raise KeyError(f"bone {name!r} not in motion") from None

    def with_channels(self, rotations: np.ndarray, locations: np.ndarray, scales: np.ndarray,
                      frame_start: float | None = None) -> "Motion":
        """A copy sharing the skeleton with new channel arrays."""
        return replace(self, rotations=rotations, locations=locations, scales=scales,
                       frame_start=self.frame_start if frame_start is None else frame_start)


def _pose_transforms(motion, frames=None):
    """Armature-space pose rotations*scales (B, F, 3, 3) and heads (B, F, 3), bone-major so
    every bone's slice is contiguous in the FK chain."""
    sel = slice(None) if frames is None else frames
    basis = quat.to_matrix(np.swapaxes(motion.rotations[sel], 0, 1))          # (B, F, 3, 3)
    basis *= np.swapaxes(motion.scales[sel], 0, 1)[..., None, :]
    loc = np.swapaxes(motion.locations[sel], 0, 1)                            # (B, F, 3)
    b, f = basis.shape[:2]
    rest = motion.rest
    rot = np.empty((b, f, 3, 3))
    head = np.empty((b, f, 3))
    for i, p in enumerate(motion.parents):
        rel = rest[i] if p < 0 else np.linalg.inv(rest[p]) @ rest[i]
        local_rot = rel[:3, :3] @ basis[i]
        # Blender ignores location on connected bones
        local_head = (np.broadcast_to(rel[:3, 3], (f, 3)) if motion.connected[i]
                      else loc[i] @ rel[:3, :3].T + rel[:3, 3])
        if p < 0:
            rot[i], head[i] = local_rot, local_head
        else:
            rot[i] = rot[p] @ local_rot
            head[i] = (rot[p] @ local_head[..., None])[..., 0] + head[p]
    return rot, head


def joint_positions(motion: Motion, frames: Sequence[int] | np.ndarray | None = None,
                    tails: bool = False) -> np.ndarray | tuple[np.ndarray, np.ndarray]:
    """Armature-space bone head positions (F, B, 3); with ``tails`` also tails (F, B, 3)."""
    rot, head = _pose_transforms(motion, frames)
    heads = np.ascontiguousarray(np.swapaxes(head, 0, 1))
    if not tails:
        return heads
    y_axis = np.swapaxes(rot[..., :, 1], 0, 1)
    return heads, heads + y_axis * motion.lengths[None, :, None]


def subset(motion: Motion, names: Iterable[str]) -> Motion:
    """The Motion of bones ``names`` and their ancestors only (parents first, as before), so
    FK of a few bones does not pay for the whole rig."""
    keep = set()
    for name in names:
        i = motion.bone_index(name)
        while i >= 0 and i not in keep:
            keep.add(i)
            i = int(motion.parents[i])
    idx = sorted(keep)
    new_index = {old: k for k, old in enumerate(idx)}
    return replace(
        motion, bone_names=[motion.bone_names[i] for i in idx],
        parents=np.array([new_index[motion.parents[i]] if motion.parents[i] >= 0 else -1
                          for i in idx]),
        rest=motion.rest[idx], lengths=motion.lengths[idx], rotations=motion.rotations[:, idx],
        locations=motion.locations[:, idx], scales=motion.scales[:, idx],
        connected=motion.connected[idx])


def transform_points(matrix: ArrayLike, points: np.ndarray) -> np.ndarray:
    """Apply a 4x4 matrix to points (..., 3)."""
    matrix = np.asarray(matrix, dtype=np.float64)
    return points @ matrix[:3, :3].T + matrix[:3, 3]
