"""Canonical-joint positions -> model features and back (shared by training and the add-on).

Model space, exactly:

1. **Axes and units.** World positions are converted to a Y-up frame in millimetres:
   ``up_axis=1`` (BVH, Y up) keeps (x, y, z); ``up_axis=2`` (Blender, Z up) maps
   (x, y, z) -> (x, z, -y), the inverse of Blender's BVH import rotation. ``unit_to_mm``
   scales the source unit (10 for BVH centimetres, 1000 for Blender metres).
2. **Rate.** Positions are resampled to the model rate (25 fps) by linear interpolation
   of joint positions, aligned on the *last* available sample (the current frame).
3. **Reference pose.** Each model window is expressed in the frame of its last observed
   pose: the origin is that pose's hips joint (all three coordinates), and a rotation about
   +Y turns its heading to +Z. Heading = horizontal part of
   ``cross(across, up)`` with ``across = (hip_l - hip_r) + (shoulder_l - shoulder_r)``.
   The hips trajectory is kept, so predictions carry the global motion; the transform is
   rigid, so MPJPE is the same in model and world space.
4. **Layout.** Features are (..., frames, 3 * J) float32, joint-major (x, y, z of joint 0,
   then joint 1, ...), joints in :data:`~.skeleton.CANONICAL_JOINTS` order.
"""
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike

from .body import BodyNorm
from .motion import Motion, joint_positions
from .rig_mapping import map_motion
from .skeleton import CANONICAL_JOINTS, MappingError

_J = {name: i for i, name in enumerate(CANONICAL_JOINTS)}


def canonical_positions(motion: Motion, mapping: dict[str, str] | None = None) -> np.ndarray:
    """World (armature-space) positions (F, 19, 3) of the canonical joints of ``motion``.

    mapping: {joint: bone name}; by default found from the skeleton
    (:func:`~.rig_mapping.map_motion`). Raises :class:`~.skeleton.MappingError` when the rig
    cannot be mapped or the mapping names a bone the motion lacks.
    """
    if mapping is None:
        mapping = map_motion(motion).bones
    missing = [j for j in CANONICAL_JOINTS if mapping.get(j) not in motion.bone_names]
    if missing:
        raise MappingError("mapping has no bone of this rig for: " + ", ".join(missing))
    idx = [motion.bone_index(mapping[j]) for j in CANONICAL_JOINTS]
    return joint_positions(motion)[:, idx]


def resample(positions: ArrayLike, src_fps: float, dst_fps: float, end_aligned: bool = True,
             count: int | None = None) -> np.ndarray:
    """Linear resampling of (F, ...) samples from ``src_fps`` to ``dst_fps``.

    ``end_aligned`` puts the last output sample on the last input sample (history use);
    otherwise the first output sample is the first input sample. ``count`` limits the number
    of output samples (the most recent ones when end-aligned).
    """
    positions = np.asarray(positions, dtype=np.float64)
    f = positions.shape[0]
    if f == 0:
        return positions.copy()
    duration = (f - 1) / float(src_fps)
    n = int(np.floor(duration * dst_fps + 1e-9)) + 1
    if count is not None:
        n = min(n, int(count))
    k = np.arange(n, dtype=np.float64)
    t = (duration - k[::-1] / dst_fps) if end_aligned else k / dst_fps
    s = np.clip(t * src_fps, 0.0, f - 1)
    lo = np.floor(s).astype(np.int64)
    hi = np.minimum(lo + 1, f - 1)
    w = (s - lo).reshape((-1,) + (1,) * (positions.ndim - 1))
    return positions[lo] * (1.0 - w) + positions[hi] * w


def world_to_yup_mm(points: ArrayLike, up_axis: int = 1, unit_to_mm: float = 10.0) -> np.ndarray:
    """World points (..., 3) -> Y-up millimetres."""
    p = np.asarray(points, dtype=np.float64) * unit_to_mm
    if up_axis == 1:
        return p
    if up_axis == 2:
        return np.stack((p[..., 0], p[..., 2], -p[..., 1]), axis=-1)
    raise ValueError("up_axis must be 1 (Y up) or 2 (Z up)")


def yup_mm_to_world(points: ArrayLike, up_axis: int = 1, unit_to_mm: float = 10.0) -> np.ndarray:
    """Inverse of :func:`world_to_yup_mm`."""
    p = np.asarray(points, dtype=np.float64) / unit_to_mm
    if up_axis == 1:
        return p
    if up_axis == 2:
        return np.stack((p[..., 0], -p[..., 2], p[..., 1]), axis=-1)
    raise ValueError("up_axis must be 1 (Y up) or 2 (Z up)")


def heading_rotation(pose: np.ndarray) -> np.ndarray:
    """Rotations (..., 3, 3) about +Y turning the heading of Y-up poses (..., J, 3) to +Z."""
    across = (pose[..., _J["hip_l"], :] - pose[..., _J["hip_r"], :]
              + pose[..., _J["shoulder_l"], :] - pose[..., _J["shoulder_r"], :])
    # forward = cross(across, +Y), horizontal by construction
    fx, fz = -across[..., 2], across[..., 0]
    yaw = np.arctan2(fx, fz)
    c, s = np.cos(yaw), np.sin(yaw)
    zero, one = np.zeros_like(c), np.ones_like(c)
    # R_y(-yaw): maps (sin yaw, 0, cos yaw) to (0, 0, 1)
    return np.stack((np.stack((c, zero, -s), -1),
                     np.stack((zero, one, zero), -1),
                     np.stack((s, zero, c), -1)), -2)


@dataclass
class ModelFrame:
    """Rigid map between world positions and a model window (batched over leading axes).

    origin (..., 3) and rotation (..., 3, 3) are in Y-up millimetres; ``up_axis`` and
    ``unit_to_mm`` describe the world. ``body`` (body-invariant models,
    :mod:`.body`): the map between the performers' bodies and the canonical one, which
    :meth:`normalise` and :meth:`denormalise` apply (without it they change nothing).
    """
    origin: np.ndarray
    rotation: np.ndarray
    up_axis: int = 1
    unit_to_mm: float = 10.0
    body: BodyNorm | None = None

    def normalise(self, model: ArrayLike) -> np.ndarray:
        """Model-space mm (B, F, J, 3) of the performers -> the model's body."""
        return np.asarray(model, np.float64) if self.body is None else self.body.to_canonical(model)

    def denormalise(self, model: ArrayLike) -> np.ndarray:
        """The model's body (B, F, J, 3) -> model-space mm of the performers."""
        return (np.asarray(model, np.float64) if self.body is None
                else self.body.from_canonical(model))

    def model_to_yup(self, model: ArrayLike) -> np.ndarray:
        """Model-space mm (..., F, J, 3) -> Y-up mm (the inverse of :meth:`yup_to_model`)."""
        p = np.einsum("...ji,...fkj->...fki", self.rotation, np.asarray(model, np.float64))
        return p + self.origin[..., None, None, :]

    def yup_to_model(self, points: ArrayLike) -> np.ndarray:
        """Y-up mm points (..., F, J, 3) -> model-space mm."""
        p = np.asarray(points, dtype=np.float64) - self.origin[..., None, None, :]
        return np.einsum("...ij,...fkj->...fki", self.rotation, p)

    def to_model(self, world: ArrayLike) -> np.ndarray:
        """World positions (..., F, J, 3) -> model-space mm (..., F, J, 3)."""
        return self.yup_to_model(world_to_yup_mm(world, self.up_axis, self.unit_to_mm))

    def to_world(self, model: ArrayLike) -> np.ndarray:
        """Model-space mm (..., F, J, 3) -> world positions in the world's axes and units."""
        return yup_mm_to_world(self.model_to_yup(model), self.up_axis, self.unit_to_mm)


def model_frame_from_yup(ref_pose: ArrayLike, up_axis: int = 1,
                         unit_to_mm: float = 10.0) -> ModelFrame:
    """ModelFrame whose origin/heading come from Y-up mm reference poses (..., J, 3)."""
    ref_pose = np.asarray(ref_pose, dtype=np.float64)
    return ModelFrame(ref_pose[..., _J["hips"], :].copy(), heading_rotation(ref_pose),
                      up_axis, unit_to_mm)


def identity_frame(batch: int, up_axis: int = 1, unit_to_mm: float = 10.0) -> ModelFrame:
    """ModelFrame that keeps Y-up mm positions as they are (H3.6M: root already zeroed)."""
    return ModelFrame(np.zeros((batch, 3)), np.tile(np.eye(3), (batch, 1, 1)), up_axis,
                      unit_to_mm)


def model_frame(world_ref_pose: ArrayLike, up_axis: int = 1,
                unit_to_mm: float = 10.0) -> ModelFrame:
    """ModelFrame of world reference poses (..., J, 3) (usually the last observed pose)."""
    return model_frame_from_yup(world_to_yup_mm(world_ref_pose, up_axis, unit_to_mm),
                                up_axis, unit_to_mm)


def flatten(model_positions: ArrayLike) -> np.ndarray:
    """(..., F, J, 3) -> float32 features (..., F, 3J)."""
    a = np.asarray(model_positions)
    return a.reshape(a.shape[:-2] + (-1,)).astype(np.float32)


def unflatten(features: ArrayLike, joints: int = len(CANONICAL_JOINTS)) -> np.ndarray:
    """(..., F, 3J) -> (..., F, J, 3)."""
    a = np.asarray(features)
    return a.reshape(a.shape[:-1] + (joints, 3))
