"""The ``Motion`` container and numpy forward kinematics.

A Motion is an armature's animation sampled on a frame grid: local pose channels of
every bone (quaternion rotation, location, scale, in each bone's rest space, as Blender
stores them) plus the rest pose, so world-space joint positions for all frames come
from one vectorised pass over the bone hierarchy.
"""
from dataclasses import dataclass, field, replace

import numpy as np

from . import quaternions as quat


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
    def num_frames(self):
        """Number of sampled frames."""
        return self.rotations.shape[0]

    @property
    def frames(self):
        """Frame numbers of the samples."""
        return self.frame_start + np.arange(self.num_frames, dtype=np.float64)

    def bone_index(self, name):
        """Index of bone ``name``; raises KeyError with the name when absent."""
        try:
            return self.bone_names.index(name)
        except ValueError:
            raise KeyError(f"bone {name!r} not in motion") from None

    def with_channels(self, rotations, locations, scales, frame_start=None):
        """A copy sharing the skeleton with new channel arrays."""
        return replace(self, rotations=rotations, locations=locations, scales=scales,
                       frame_start=self.frame_start if frame_start is None else frame_start)


def rest_pose(motion):
    """Motion channels of the rest pose for ``frames`` frames: identity everywhere."""
    f, b = motion.num_frames, len(motion.bone_names)
    rot = np.zeros((f, b, 4))
    rot[..., 0] = 1.0
    return rot, np.zeros((f, b, 3)), np.ones((f, b, 3))


def pose_matrices(motion, frames=None):
    """Armature-space pose matrices (F, B, 4, 4) of every bone (Blender ``PoseBone.matrix``)."""
    sel = slice(None) if frames is None else frames
    rot = motion.rotations[sel]
    loc = motion.locations[sel].copy()
    scl = motion.scales[sel]
    loc[:, motion.connected] = 0.0            # Blender ignores location on connected bones
    f, b = rot.shape[:2]
    basis = np.zeros((f, b, 4, 4))
    basis[..., :3, :3] = quat.to_matrix(rot) * scl[..., None, :]
    basis[..., :3, 3] = loc
    basis[..., 3, 3] = 1.0
    rest = motion.rest
    out = np.empty_like(basis)
    for i, p in enumerate(motion.parents):
        if p < 0:
            out[:, i] = rest[i] @ basis[:, i]
        else:
            rel = np.linalg.inv(rest[p]) @ rest[i]
            out[:, i] = out[:, p] @ (rel @ basis[:, i])
    return out


def joint_positions(motion, frames=None, tails=False):
    """Armature-space bone head positions (F, B, 3); with ``tails`` also tails (F, B, 3)."""
    m = pose_matrices(motion, frames)
    heads = m[..., :3, 3]
    if not tails:
        return heads
    return heads, heads + m[..., :3, 1] * motion.lengths[None, :, None]


def transform_points(matrix, points):
    """Apply a 4x4 matrix to points (..., 3)."""
    matrix = np.asarray(matrix, dtype=np.float64)
    return points @ matrix[:3, :3].T + matrix[:3, 3]
