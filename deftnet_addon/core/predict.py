"""Run the shipped predictors with onnxruntime: history of joint positions -> future poses.

:class:`Predictor` loads ``models.json`` and creates each ONNX session once. A prediction
takes world-space canonical joint positions (any fps, any up axis and unit), resamples them
to the model rate (25 fps) ending on the current frame, builds the model inputs with
:func:`.windows.model_inputs` (DeFT's dual window needs the gait period: from the action's
contacts, given directly, or estimated from the motion by autocorrelation, which the
returned info says), and rolls the 10-frame graph forward on the extended history as
method.md B.9 does, re-expressing each pass in the frame of its newest pose, until the
requested number of 25 fps frames exists. Results are world positions at the same units.
Models trained on the paper's Human3.6M 22 joints (``"skeleton": "h36m22"`` in
``models.json``) run through :meth:`Predictor.rollout_yup` on root-zeroed H3.6M positions,
without the per-window reference frame; the armature-facing methods refuse them.
"""
import os
from dataclasses import dataclass, field

import numpy as np

from . import body, h36m_layout
from .config import (CANONICAL_SKELETON, CycleTooShortError, canonical_bones,
                     history_shift, load_config, shift_cycle, skeleton_of)
from .features import resample, world_to_yup_mm, yup_mm_to_world
from .period import estimate_period, period_from_contacts
from .pose_blend import blend_pose, prepared
from .skeleton import CANONICAL_JOINTS
from .windows import HistoryError, model_inputs, required_history
from .errors import DeftNetError

__all__ = ["Predictor", "PredictError", "HistoryError", "Prediction", "onnxruntime_version"]


class PredictError(DeftNetError, RuntimeError):
    """A predictor that cannot run (missing runtime, missing or corrupt model, bad input)."""


def _version_tuple(text):
    out = []
    for part in str(text).split(".")[:3]:
        digits = "".join(ch for ch in part if ch.isdigit())
        out.append(int(digits) if digits else 0)
    return tuple(out + [0] * (3 - len(out)))


def onnxruntime_version():
    """The installed onnxruntime version string, or None when it cannot be imported."""
    try:
        import onnxruntime
    except Exception:                                         # noqa: BLE001 (any import failure)
        return None
    return getattr(onnxruntime, "__version__", "unknown")


def _import_ort(minimum):
    try:
        import onnxruntime as ort
    except Exception as exc:                                  # noqa: BLE001
        raise PredictError(f"onnxruntime is not available ({exc}); the predictors need "
                           f"onnxruntime >= {minimum}") from None
    version = getattr(ort, "__version__", "0")
    if _version_tuple(version) < _version_tuple(minimum):
        raise PredictError(f"onnxruntime {version} is too old; the predictors need >= {minimum}")
    return ort


@dataclass
class Prediction:
    """Future poses: positions (B, frames, J, 3) in world units/axes, at ``fps``.

    times (frames,): seconds after the current frame; info: model, period (model frames),
    period_source ('given', 'contacts' or 'estimated'), shift, history_frames, ...
    """
    positions: np.ndarray
    times: np.ndarray
    fps: float
    info: dict = field(default_factory=dict)


class Predictor:
    """onnxruntime sessions for the shipped models (created once, ``threads`` intra-op).

    ``pose_blend`` False forecasts with the networks alone (a model's ``pose_blend``
    weights are still checked, not applied)."""

    def __init__(self, model_dir=None, threads=1, models=None, pose_blend=True):
        self.config = load_config(model_dir)
        self.pose_blend = bool(pose_blend)
        self.model_dir = self.config["_dir"]
        self.fps = float(self.config["fps"])
        self.n_input = int(self.config["input_frames"])
        self.n_output = int(self.config["output_frames"])
        self.joints = tuple(self.config["joints"])
        self.skeleton = skeleton_of(self.config)
        expected = {CANONICAL_SKELETON: CANONICAL_JOINTS, h36m_layout.SKELETON: h36m_layout.JOINTS}
        if self.skeleton not in expected:
            raise PredictError(f"models.json names an unknown skeleton {self.skeleton!r}")
        if self.joints != tuple(expected[self.skeleton]):
            raise PredictError(f"models.json joint order differs from the {self.skeleton} skeleton")
        ort = _import_ort(self.config.get("min_onnxruntime", "1.14.0"))
        self.ort_version = ort.__version__
        self.threads = int(threads)
        self.sessions = {}
        self.blends = {}                 # model -> its pose_blend weights, as arrays
        for name in (models or self.config["models"].keys()):
            if name not in self.config["models"]:
                raise PredictError(f"unknown model {name!r}; known: "
                                   + ", ".join(self.config["models"]))
            self.sessions[name] = self._session(ort, name)
            if "pose_blend" in self.config["models"][name]:
                try:
                    self.blends[name] = prepared(self.config["models"][name]["pose_blend"])
                except ValueError as exc:
                    raise PredictError(f"models.json, {name}: {exc}") from None

    def _session(self, ort, name):
        path = os.path.join(self.model_dir, self.config["models"][name]["file"])
        if not os.path.isfile(path):
            raise PredictError(f"model file missing: {path}")
        opts = ort.SessionOptions()
        opts.intra_op_num_threads = self.threads
        opts.inter_op_num_threads = 1
        opts.graph_optimization_level = ort.GraphOptimizationLevel.ORT_ENABLE_ALL
        try:
            sess = ort.InferenceSession(path, sess_options=opts,
                                        providers=["CPUExecutionProvider"])
        except Exception as exc:                              # noqa: BLE001 (ORT raises its own types)
            raise PredictError(f"model file {path} is corrupt or unreadable: {exc}") from None
        shape = sess.get_inputs()[0].shape
        if len(shape) != 3 or shape[1] != self.n_input:
            raise PredictError(f"model {path} has input shape {shape}, expected "
                               f"[batch, {self.n_input}, features]")
        return sess

    # ---- low level: 25 fps Y-up mm histories -------------------------------------------
    def shift_for(self, model, period):
        """Dual-window shift in model frames (None for a single-window model)."""
        mcfg = self.config["models"][model]
        if not mcfg.get("dual_window"):
            return None
        if period is None or not np.isfinite(period) or period <= 0:
            raise PredictError(f"{model} needs a gait period")
        try:
            return history_shift(mcfg, period)
        except CycleTooShortError as exc:
            raise PredictError(f"{model}: {exc}") from None

    def frames_needed(self, model, period=None):
        """History frames at the model rate ``model`` needs."""
        return required_history(self.n_input, self.shift_for(model, period))

    def run(self, model, inputs):
        """One graph pass: inputs (B, N, D) float32 -> (B, T, 3J) model-space mm."""
        sess = self.sessions[model]
        x = np.ascontiguousarray(inputs, dtype=np.float32)
        return sess.run(None, {sess.get_inputs()[0].name: x})[0]

    def rollout_yup(self, model, history, frames=None, shifts=None, bones=None):
        """Future Y-up mm poses (B, frames, J, 3) from histories (B, H, J, 3) at 25 fps.

        bones (B, J) or (J,): the performers' bone lengths in mm (a body-invariant model's
        forecast has exactly these), by default measured on the histories. A model with
        ``pose_blend`` weights gets its pose blended with the last and the last cycle's
        (:mod:`.pose_blend`)."""
        frames = int(frames or self.config.get("rollout_frames", 25))
        ext = np.asarray(history, dtype=np.float64)
        j = ext.shape[2]
        canonical = canonical_bones(self.config, model)
        produced = 0
        while produced < frames:
            x, frame = model_inputs(ext, self.n_input, shifts,
                                    reframe=self.skeleton == CANONICAL_SKELETON,
                                    canonical_bones=canonical, performer_bones=bones)
            y = self.run(model, x).reshape(len(ext), self.n_output, j, 3)
            inv = frame.model_to_yup(frame.denormalise(y))
            ext = np.concatenate((ext, inv), axis=1)
            produced += self.n_output
        out = ext[:, ext.shape[1] - produced:][:, :frames]
        weights = self.blends.get(model) if self.pose_blend else None
        if weights is None or self.skeleton != CANONICAL_SKELETON:
            return out
        history = ext[:, :ext.shape[1] - produced]
        lengths = body.bone_lengths(history) if bones is None else bones
        cycle = None if shifts is None else shift_cycle(self.config["models"][model], shifts)
        return blend_pose(out, history, weights, lengths, cycle)

    # ---- high level: world positions at any fps ----------------------------------------
    def _require_canonical(self):
        if self.skeleton != CANONICAL_SKELETON:
            raise PredictError(f"the models in {self.model_dir} are for the {self.skeleton} "
                               "skeleton (Human3.6M joints), not the add-on's canonical joints; "
                               "use scripts/evaluate.py --format h36m with them")

    def resolve_period(self, positions_yup_25, period=None, contacts=None, source_fps=None):
        """(period in model frames, source) from a given period, contacts, or the motion."""
        if period is not None:
            return float(period) * self.fps / float(source_fps or self.fps), "given"
        if contacts is not None and len(contacts) >= 2:
            return period_from_contacts(contacts, source_fps or self.fps, self.fps), "contacts"
        est, score = estimate_period(positions_yup_25, self.fps)
        if est is None:
            raise PredictError("no contacts and the motion is too short to estimate a period")
        return est, f"estimated (autocorrelation {score:.2f})"

    def predict(self, positions, fps, model="deftnet", period=None, contacts=None,
                frames=None, up_axis=2, unit_to_mm=1000.0):
        """Future world poses after the last frame of ``positions``.

        positions: (F, 19, 3) or (B, F, 19, 3) canonical joints in world space, sampled at
        ``fps`` (Blender default: Z up, metres); period: gait cycle in *source* frames, or
        contacts: source frame indices of right-foot contacts (used when no period is given;
        estimated from the motion when neither is). Returns a :class:`Prediction` at 25 fps.
        """
        self._require_canonical()
        if model not in self.sessions:
            raise PredictError(f"model {model!r} is not loaded; loaded: "
                               + ", ".join(self.sessions))
        pos = np.asarray(positions, dtype=np.float64)
        single = pos.ndim == 3
        if single:
            pos = pos[None]
        if pos.ndim != 4 or pos.shape[2:] != (len(self.joints), 3):
            raise PredictError(f"positions must be (frames, {len(self.joints)}, 3), got "
                               f"{np.shape(positions)}")
        if not np.isfinite(pos).all():
            raise PredictError("joint positions contain NaN or infinite values")
        yup = world_to_yup_mm(np.moveaxis(pos, 1, 0), up_axis, unit_to_mm)   # (F, B, J, 3)
        hist = np.moveaxis(resample(yup, fps, self.fps, end_aligned=True), 0, 1)
        info = {"model": model, "history_frames": int(hist.shape[1]), "fps": self.fps,
                "onnxruntime": self.ort_version}
        shift = None
        if self.config["models"][model].get("dual_window"):
            p, src = self.resolve_period(hist[0], period, contacts, fps)
            shift = self.shift_for(model, p)
            info.update(period=p, period_source=src, shift=shift)
        need = required_history(self.n_input, shift)
        if hist.shape[1] < need:
            raise HistoryError(
                f"history too short for {model}: needs {need} frames at {self.fps:g} fps "
                f"({(need - 1) / self.fps:.2f} s, {int(np.ceil((need - 1) * fps / self.fps)) + 1} "
                f"frames at {fps:g} fps), got {hist.shape[1]}")
        back = self._source_frames_back(need, fps)
        fut = self.rollout_yup(model, hist[:, -need:], frames, shift,
                               body.bone_lengths(np.moveaxis(yup[-back - 1:], 0, 1)))
        world = yup_mm_to_world(fut, up_axis, unit_to_mm)
        times = np.arange(1, world.shape[1] + 1) / self.fps
        return Prediction(world[0] if single else world, times, self.fps, info)

    def _source_frames_back(self, need, fps):
        """Source frames (at ``fps``) a history of ``need`` model frames reaches back."""
        return int(np.ceil((need - 1) * fps / self.fps - 1e-9))

    def predict_action(self, positions, fps, model="deftnet", at=None, period=None,
                       contacts=None, frames=None, up_axis=2, unit_to_mm=1000.0, batch=32):
        """Predictions at many frames of one action, batched (for baking ghosts).

        positions (F, 19, 3) world at ``fps``; at: source frame indices to predict from
        (default: every frame with enough history). Returns (frames_used, Prediction) with
        positions (len(frames_used), frames, 19, 3).
        """
        self._require_canonical()
        pos = np.asarray(positions, dtype=np.float64)
        if not np.isfinite(pos).all():
            raise PredictError("joint positions contain NaN or infinite values")
        yup = world_to_yup_mm(pos, up_axis, unit_to_mm)
        info = {"model": model, "fps": self.fps, "onnxruntime": self.ort_version}
        shift = None
        if self.config["models"][model].get("dual_window"):
            whole = resample(yup, fps, self.fps, end_aligned=False)
            p, src = self.resolve_period(whole, period, contacts, fps)
            shift = self.shift_for(model, p)
            info.update(period=p, period_source=src, shift=shift)
        need = required_history(self.n_input, shift)
        first = self._source_frames_back(need, fps)
        at = np.arange(first, len(pos)) if at is None else np.asarray(at, dtype=np.int64)
        at = at[at >= first]
        offsets = np.arange(-first, 1)                        # each history's source frames
        if len(at) == 0:
            raise HistoryError(f"action too short for {model}: needs {first + 1} frames at "
                               f"{fps:g} fps")
        # resample every history at once: times t_a - k / model_fps
        k = np.arange(need - 1, -1, -1, dtype=np.float64)
        s = at[:, None] - k[None, :] * fps / self.fps
        lo = np.clip(np.floor(s).astype(np.int64), 0, len(pos) - 1)
        hi = np.minimum(lo + 1, len(pos) - 1)
        w = (s - lo)[..., None, None]
        out = []
        for i in range(0, len(at), batch):
            sl = slice(i, i + batch)
            hist = yup[lo[sl]] * (1 - w[sl]) + yup[hi[sl]] * w[sl]
            # the performer's bones: medians over the history's source frames, as predict()
            # measures them (a canonical bone spanning several rig bones changes length)
            bones = body.bone_lengths(yup[at[sl, None] + offsets[None, :]])
            out.append(self.rollout_yup(model, hist, frames, shift, bones))
        fut = yup_mm_to_world(np.concatenate(out), up_axis, unit_to_mm)
        times = np.arange(1, fut.shape[1] + 1) / self.fps
        return at, Prediction(fut, times, self.fps, info)
