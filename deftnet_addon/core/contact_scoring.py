"""Scoring detected contacts against labelled strikes (e.g. force-plate onsets), in seconds.

Only the neighbourhood of a labelled strike is scored (a walkway trial labels the steps on
its plates, not the others): each strike owns the detections within ``window`` of it; the
nearest one is its hit, any other one is an extra, none is a miss.
"""
from collections.abc import Iterable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import ArrayLike


@dataclass(frozen=True)
class Matches:
    """Per labelled strike: offset (detected - truth, s; NaN for a miss) and extras count."""
    offsets: np.ndarray
    extras: np.ndarray


def match_strikes(detected: ArrayLike, truth: ArrayLike, window: ArrayLike) -> Matches:
    """Match detection times to labelled strike times (seconds) of one foot of one trial.

    window: half-width (s) of each strike's neighbourhood, scalar or one per strike; a
    detection in two neighbourhoods belongs to the nearer strike.
    """
    detected = np.sort(np.asarray(detected, dtype=np.float64))
    truth = np.asarray(truth, dtype=np.float64)
    window = np.broadcast_to(np.asarray(window, dtype=np.float64), truth.shape)
    offsets = np.full(len(truth), np.nan)
    extras = np.zeros(len(truth), dtype=np.int64)
    if len(truth) == 0 or len(detected) == 0:
        return Matches(offsets, extras)
    gap = detected[:, None] - truth[None, :]
    owner = np.argmin(np.abs(gap), axis=1)
    inside = np.abs(gap[np.arange(len(detected)), owner]) <= window[owner]
    for k in range(len(truth)):
        mine = gap[inside & (owner == k), k]
        if len(mine):
            offsets[k] = mine[np.argmin(np.abs(mine))]
            extras[k] = len(mine) - 1
    return Matches(offsets, extras)


def summarize(offsets: ArrayLike, extras: ArrayLike, tolerances: Iterable[float]) -> dict[str, Any]:
    """Figures of many matches: ``n``, ``hits`` (fraction within each tolerance, s),
    ``median``/``p10``/``p90`` of the hit offsets (s), ``misses`` and ``extras`` (counts)."""
    offsets = np.asarray(offsets, dtype=np.float64)
    found = offsets[~np.isnan(offsets)]
    n = len(offsets)
    hits = {tol: (float(np.sum(np.abs(found) <= tol + 1e-9)) / n if n else float("nan"))
            for tol in tolerances}
    spread = (np.percentile(found, [50, 10, 90]) if len(found) else np.full(3, np.nan))
    return {"n": n, "hits": hits, "median": float(spread[0]), "p10": float(spread[1]),
            "p90": float(spread[2]), "misses": int(n - len(found)),
            "extras": int(np.sum(extras))}
