"""Reading the predictors' constants (``models/models.json``): nothing is hard-coded twice."""
import json
import os
from typing import Any

import numpy as np

from .errors import DeftNetError

MODELS_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "models")
CONFIG_NAME = "models.json"
CANONICAL_SKELETON = "canonical19"
REQUIRED_KEYS = ("fps", "joints", "input_frames", "output_frames")
"""Constants every ``models.json`` holds besides ``models`` (the predictor reads them)."""


class ModelConfigError(DeftNetError, ValueError):
    """A missing or unreadable model configuration."""


def load_config(model_dir: str | None = None) -> dict[str, Any]:
    """The parsed ``models.json`` of ``model_dir`` (default: the shipped models)."""
    path = os.path.join(model_dir or MODELS_DIR, CONFIG_NAME)
    try:
        with open(path, "r", encoding="utf-8") as fh:
            cfg = json.load(fh)
    except FileNotFoundError:
        raise ModelConfigError(f"model configuration not found: {path}") from None
    except (OSError, ValueError) as exc:
        raise ModelConfigError(f"model configuration {path} is unreadable: {exc}") from None
    if not isinstance(cfg, dict) or not isinstance(cfg.get("models"), dict):
        raise ModelConfigError(f"model configuration {path} has no models")
    missing = [k for k in REQUIRED_KEYS if k not in cfg]
    if missing:
        raise ModelConfigError(f"model configuration {path} lacks {', '.join(missing)}")
    cfg["_dir"] = os.path.dirname(os.path.abspath(path))
    return cfg


class CycleTooShortError(DeftNetError, ValueError):
    """A gait cycle too short for a dual-window model's offset (its shift would be < 1)."""


def history_shift(model_cfg: dict[str, Any], period: float) -> int:
    """Frames between a pose and its dual-window partner: round(cycles * period) + offset;
    :class:`CycleTooShortError` when that is below 1 (a negative offset, a short cycle)."""
    offset = int(model_cfg.get("offset", 0))
    shift = int(round(model_cfg.get("period_cycles", 1) * float(period))) + offset
    if shift < 1:
        raise CycleTooShortError(f"a gait cycle of {float(period):.1f} frames is too short "
                                 f"(its second window needs {1 - offset} frames or more)")
    return shift


def shift_cycle(model_cfg: dict[str, Any], shift: Any) -> np.ndarray:
    """The gait cycle (whole frames) behind dual-window ``shift`` (an int or an array): the
    inverse of :func:`history_shift`."""
    frames = np.asarray(shift, dtype=np.float64) - int(model_cfg.get("offset", 0))
    return np.rint(frames / float(model_cfg.get("period_cycles", 1))).astype(np.int64)


def skeleton_of(cfg: dict[str, Any]) -> str:
    """The skeleton a configuration's models are for: ``"canonical19"`` (the add-on's joints,
    the default) or ``"h36m22"`` (the paper's Human3.6M joints, :mod:`.h36m_layout`)."""
    return cfg.get("skeleton", CANONICAL_SKELETON)


def canonical_bones(cfg: dict[str, Any], model: str) -> list[float] | None:
    """The canonical bone lengths (mm, one per joint) of a body-invariant ``model``
    (``"body_invariant": true``), else None: the model sees the performer's own body."""
    if not cfg["models"][model].get("body_invariant"):
        return None
    try:
        return cfg["body"]["canonical_bone_mm"]
    except KeyError:
        raise ModelConfigError(f"{model} is body-invariant but models.json has no "
                               "body.canonical_bone_mm") from None
