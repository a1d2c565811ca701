"""The prediction service of the previews, without Blender: the predictor, one cached
forecast per action, and bakes that run chunk by chunk and can stop after any chunk.

A :class:`Forecast` holds one action's world-space canonical joints and, per model, the
future predicted from each frame (``(frames, rollout, joints, 3)`` float32, NaN rows where
none exists yet), filled on demand by :meth:`Forecast.prediction` or chunk by chunk by a
:class:`BakeJob`. A :class:`ForecastService` owns the predictor (its ONNX sessions created
once per thread count) and the forecasts, keyed by a :class:`ForecastKey` that names
everything whose change makes a forecast stale; it keeps one action per armature.
"""
from dataclasses import dataclass
from typing import Callable, NamedTuple, Optional, Sequence

import numpy as np

from . import preview
from .errors import DeftNetError
from .features import resample, world_to_yup_mm
from .predict import Predictor
from .skeleton import CANONICAL_PARENTS

TRUTH = "ground_truth"
MODELS = ("histrep", "deftnet")                  # keys of models.json, in display order
BAKE_CHUNK = 8                                   # predictions per bake step (~0.1 s on one core)


class ForecastError(DeftNetError, ValueError):
    """A forecast that cannot be made (no predictor, a model that cannot run, a stale bake)."""


class ForecastKey(NamedTuple):
    """What a forecast depends on: the armature and action names, the action's frame range,
    the armature's world matrix (rounded) and its rig mapping ((joint, bone) pairs)."""
    owner: str
    action: str
    frame_range: tuple
    matrix: tuple
    mapping: tuple = ()


@dataclass
class ActionMotion:
    """The input of a forecast: world positions (F, J, 3) Z up of the canonical joints from
    action frame ``first`` at ``fps``, and the action's right-foot contact frames."""
    positions: np.ndarray
    first: int
    fps: float
    contacts: Sequence[int] = ()


@dataclass
class FrameForecast:
    """What one frame shows: ``poses`` {row: (K, J, 3) world or None} at ``offsets`` (model
    frames after the frame), ``messages`` {row: why it shows nothing}, ``errors`` {model:
    MPJPE (K,) in mm against the real future}."""
    frame: int
    offsets: np.ndarray
    poses: dict
    messages: dict
    errors: dict


class Forecast:
    """Every frame's predicted future of one action (see the module doc).

    positions (F, J, 3) world units; first: action frame of index 0; fps; unit_to_mm; height;
    model_fps; frames (rollout length, model frames); period (source frames) and
    period_source for DeFT, or period_error; need {model: first index with enough history};
    baked {model: (F, frames, J, 3)}; failed {model: message}.
    """

    def __init__(self, predictor, motion: ActionMotion, key: Optional[ForecastKey] = None):
        self.predictor, self.key = predictor, key
        self.positions = np.asarray(motion.positions, dtype=np.float64)
        self.first, self.fps = int(motion.first), float(motion.fps)
        self.contacts = list(motion.contacts)
        self.unit_to_mm = preview.guess_unit_to_mm(self.positions)
        self.height = preview.figure_height(self.positions)
        self.model_fps = float(predictor.fps)
        self.frames = int(predictor.config.get("rollout_frames", 25))
        self._resolve_period()
        self.baked, self.failed, self.need = {}, {}, {}
        for model in MODELS:
            self._add_model(model)

    def _resolve_period(self):
        self.period, self.period_source, self.period_error = None, "", ""
        try:
            whole = resample(world_to_yup_mm(self.positions, 2, self.unit_to_mm), self.fps,
                             self.model_fps, end_aligned=False)
            p, src = self.predictor.resolve_period(whole, None, self.contacts, self.fps)
            self.period, self.period_source = p * self.fps / self.model_fps, src
        except Exception as exc:                       # PredictError: no contacts, too short
            self.period_error = str(exc)

    def _add_model(self, model):
        if model not in getattr(self.predictor, "sessions", {}):
            self.failed[model] = f"model {model!r} is not loaded"
            return
        try:
            need = self.predictor.frames_needed(model, None if self.period is None
                                                else self.period * self.model_fps / self.fps)
        except Exception as exc:                       # PredictError: DeFT without a period
            self.failed[model] = f"{model}: {exc}; {self.period_error}".rstrip("; ")
            return
        self.need[model] = int(np.ceil((need - 1) * self.fps / self.model_fps - 1e-9))
        self.baked[model] = np.full((len(self.positions), self.frames, len(CANONICAL_PARENTS), 3),
                                    np.nan, dtype=np.float32)

    def index(self, frame: int) -> Optional[int]:
        """Index of action frame ``frame`` in the action, or None outside it."""
        i = int(frame) - self.first
        return i if 0 <= i < len(self.positions) else None

    def first_predictable(self, model: str) -> int:
        """Smallest index with enough history for ``model``."""
        return self.need[model]

    def prediction(self, model: str, i: int) -> Optional[np.ndarray]:
        """World poses (frames, J, 3) predicted from index ``i`` (cached), or None when
        ``model`` cannot predict there (``failed`` then says why)."""
        if model not in self.baked or i < self.need[model]:
            return None
        if np.isnan(self.baked[model][i, 0, 0, 0]):
            lo = max(0, i - self.need[model] - 2)
            try:
                out = self.predictor.predict(self.positions[lo:i + 1], self.fps, model,
                                             period=self.period, frames=self.frames, up_axis=2,
                                             unit_to_mm=self.unit_to_mm)
            except Exception as exc:                   # PredictError, HistoryError
                self.failed[model] = str(exc)
                return None
            self.baked[model][i] = out.positions
        return self.baked[model][i]

    def pending(self, model: str) -> np.ndarray:
        """Indices with enough history for ``model`` that have no prediction yet."""
        if model not in self.baked:
            return np.zeros(0, dtype=np.int64)
        todo = np.arange(self.need[model], len(self.positions))
        return todo[np.isnan(self.baked[model][todo, 0, 0, 0])]

    def predict_frames(self, model: str, at: np.ndarray) -> None:
        """Predict ``model`` from the indices ``at`` in one batch and store them with one
        assignment, so a chunk is cached whole or not at all."""
        at = np.asarray(at, dtype=np.int64)
        at = at[np.isnan(self.baked[model][at, 0, 0, 0])]
        if len(at) == 0:
            return
        used, out = self.predictor.predict_action(
            self.positions, self.fps, model, at=at, period=self.period, frames=self.frames,
            up_axis=2, unit_to_mm=self.unit_to_mm)
        self.baked[model][used] = out.positions

    def baked_fraction(self, model: str) -> float:
        """Share of the predictable frames of ``model`` that have a prediction."""
        if model not in self.baked:
            return 0.0
        b = self.baked[model][self.need[model]:, 0, 0, 0]
        return float(np.mean(~np.isnan(b))) if len(b) else 0.0

    def truth(self, i: Optional[int], offsets: np.ndarray) -> Optional[np.ndarray]:
        """The real future (K, J, 3) at ``offsets`` model frames after index ``i`` (NaN after
        the action's end), or None outside the action."""
        if i is None:
            return None
        t = preview.offsets_to_source(i, offsets, self.fps, self.model_fps)
        values, valid = preview.sample_frames(self.positions, t)
        return np.where(valid[:, None, None], values, np.nan)

    def future(self, frame: int, rows: Sequence[str], offsets: np.ndarray) -> FrameForecast:
        """The poses of ``rows`` (models and/or :data:`TRUTH`) at ``offsets`` after action
        frame ``frame``, why a row shows nothing, and each model's MPJPE per offset."""
        i = self.index(frame)
        truth = self.truth(i, offsets)
        poses, messages, errors = {}, {}, {}
        for row in rows:
            poses[row], why = self._row(row, frame, i, offsets, truth)
            if why:
                messages[row] = why
            if row != TRUTH and poses[row] is not None:
                errors[row] = preview.mpjpe_per_offset(poses[row], truth, self.unit_to_mm)
        return FrameForecast(int(frame), offsets, poses, messages, errors)

    def _row(self, row, frame, i, offsets, truth):
        """``(poses or None, message)`` of one row at index ``i``."""
        if i is None:
            return None, f"frame {frame} is outside the action"
        if row == TRUTH:
            return truth, "no real future after the action's end" if np.isnan(truth).all() else ""
        if row in self.failed:
            return None, self.failed[row]
        if i < self.need[row]:
            return None, (f"needs {self.need[row] + 1} frames of history "
                          f"(from frame {self.first + self.need[row]})")
        fut = self.prediction(row, i)
        if fut is None:
            return None, self.failed.get(row, "no prediction")
        return fut[offsets - 1].astype(np.float64), ""


class BakeJob:
    """Predicting every pending frame of some models of one forecast, one chunk per
    :meth:`step`. Stopped after any step, the frames done stay cached and valid and no
    frame is half written; a step on a forecast its service has dropped (the action or the
    armature changed) raises ForecastError."""

    def __init__(self, service: "ForecastService", forecast: Forecast, models: Sequence[str],
                 chunk: int = BAKE_CHUNK):
        self.forecast, self._service = forecast, service
        self._chunks = [(m, todo[s:s + chunk]) for m in models
                        for todo in (forecast.pending(m),) for s in range(0, len(todo), chunk)]
        self.total = sum(len(at) for _, at in self._chunks)
        self.done = 0

    @property
    def finished(self) -> bool:
        """Whether every chunk is done."""
        return not self._chunks

    def step(self) -> bool:
        """Bake the next chunk into the cache; returns whether chunks remain."""
        if not self._chunks:
            return False
        if not self._service.holds(self.forecast):
            raise ForecastError("the action or armature changed during the bake; bake again")
        model, at = self._chunks[0]
        self.forecast.predict_frames(model, at)
        self._chunks.pop(0)
        self.done += len(at)
        return bool(self._chunks)

    def run(self, progress: Optional[Callable[[float], None]] = None) -> int:
        """Bake every remaining chunk now, calling ``progress(done)`` after each; returns
        the number of frames baked (of every model)."""
        while self._chunks:
            self.step()
            if progress is not None:
                progress(self.done)
        return self.total

    def cancelled_message(self) -> str:
        """The report of a bake stopped before its end."""
        return f"Cancelled after {self.done} of {self.total} frames"


class ForecastService:
    """The one predictor (its sessions created once per thread count, or a stand-in set
    with :meth:`set_predictor`) and the cached forecasts, one action per armature."""

    def __init__(self, model_dir: Optional[str] = None):
        self.model_dir = model_dir
        self._predictor, self._threads, self._override = None, None, None
        self._forecasts = {}

    def set_predictor(self, predictor) -> None:
        """Use ``predictor`` (a :class:`~.predict.Predictor` or look-alike) instead of the
        shipped models; ``None`` goes back to them. Drops every forecast."""
        self._override = predictor
        self.invalidate()

    def predictor(self, threads: int = 1):
        """The predictor (created on first use and when ``threads`` changes); raises
        ForecastError when the models or onnxruntime cannot be loaded."""
        if self._override is not None:
            return self._override
        if self._predictor is None or self._threads != threads:
            try:
                self._predictor = Predictor(self.model_dir, threads=threads)
            except Exception as exc:                   # PredictError, ModelConfigError
                raise ForecastError(str(exc)) from None
            self._threads = threads
        return self._predictor

    def forecast(self, key: ForecastKey, motion: Callable[[], ActionMotion],
                 threads: int = 1) -> Forecast:
        """The forecast of ``key``; on a miss ``motion()`` reads the action and the forecast
        replaces any other of the same armature."""
        found = self._forecasts.get(key)
        if found is None:
            predictor = self.predictor(threads)
            found = Forecast(predictor, motion(), key)
            self._drop(lambda k: k.owner == key.owner)
            self._forecasts[key] = found
        return found

    def cached(self, key: ForecastKey) -> Optional[Forecast]:
        """The forecast of ``key`` if it is cached, else None."""
        return self._forecasts.get(key)

    def holds(self, forecast: Forecast) -> bool:
        """Whether ``forecast`` is still the cached one of its key."""
        return self._forecasts.get(forecast.key) is forecast

    def actions(self) -> set:
        """Names of the actions with a cached forecast."""
        return {k.action for k in self._forecasts}

    def invalidate(self, action: Optional[str] = None) -> None:
        """Drop the forecasts of ``action`` (a name), or every forecast."""
        self._drop(lambda k: action is None or k.action == action)

    def close(self) -> None:
        """Drop every forecast and the predictor's sessions."""
        self.invalidate()
        self._predictor, self._threads = None, None

    def bake_job(self, forecast: Forecast, models: Sequence[str],
                 chunk: int = BAKE_CHUNK) -> BakeJob:
        """A :class:`BakeJob` of ``models`` of ``forecast`` (one of this service's)."""
        return BakeJob(self, forecast, [m for m in models if m in forecast.baked], chunk)

    def _drop(self, which):
        for key in [k for k in self._forecasts if which(k)]:
            del self._forecasts[key]
