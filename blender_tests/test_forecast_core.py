"""The forecast service without Blender: the shipped ONNX models on a synthetic walk, the
cache and what invalidates it, each frame's rows and messages, and chunked bakes that stop
after any chunk with the cache consistent.

A plain Python with numpy, onnxruntime and pytest runs it against the repository's package;
the Blender venvs against the installed extension (whose bundled onnxruntime it then uses).
"""
import os

import numpy as np
import pytest

from helpers import installed

forecast = installed("core.forecast")
Predictor = installed("core.predict").Predictor
CANONICAL_JOINTS = installed("core.skeleton").CANONICAL_JOINTS

FPS, PERIOD, FRAMES = 24.0, 30.0, 200
_REST = {"hips": (0, 0, 0.95), "spine": (0, 0, 1.1), "chest": (0, 0, 1.3), "neck": (0, 0, 1.5),
         "head": (0, 0, 1.62), "shoulder_l": (0.18, 0, 1.45), "elbow_l": (0.2, 0, 1.17),
         "wrist_l": (0.21, 0, 0.92), "hip_l": (0.1, 0, 0.95), "knee_l": (0.1, 0.01, 0.52),
         "ankle_l": (0.1, 0, 0.09), "toe_l": (0.1, 0.14, 0.02)}


def walk(frames=FRAMES, fps=FPS, period=PERIOD, speed=1.3):
    """World positions (F, 19, 3) in metres, Z up, of a figure walking along +Y: legs and
    arms swing about the hips and shoulders once per ``period`` frames."""
    rest = {**_REST, **{k.replace("_l", "_r"): (-x, y, z) for k, (x, y, z) in _REST.items()
                        if k.endswith("_l")}}
    p = np.array([rest[j] for j in CANONICAL_JOINTS], dtype=np.float64)
    t = np.arange(frames, dtype=np.float64)
    phase = 2 * np.pi * t / period
    out = np.repeat(p[None], frames, axis=0)
    for side, sign in (("l", 1.0), ("r", -1.0)):
        for chain, pivot, amp in (("hip knee ankle toe", "hip", 0.45),
                                  ("shoulder elbow wrist", "shoulder", -0.35)):
            names = [f"{n}_{side}" for n in chain.split()]
            idx = [CANONICAL_JOINTS.index(n) for n in names]
            a = sign * amp * np.sin(phase)
            rel = p[idx] - p[CANONICAL_JOINTS.index(f"{pivot}_{side}")]
            y = np.cos(a)[:, None] * rel[None, :, 1] - np.sin(a)[:, None] * rel[None, :, 2]
            z = np.sin(a)[:, None] * rel[None, :, 1] + np.cos(a)[:, None] * rel[None, :, 2]
            out[:, idx, 1] = p[idx[0], 1] + y
            out[:, idx, 2] = p[idx[0], 2] + z
    out[:, :, 1] += speed * t[:, None] / fps
    out[:, :, 2] += 0.02 * np.cos(2 * phase)[:, None]
    return out


def motion(first=1):
    contacts = [first + int(round(k * PERIOD)) for k in range(FRAMES // int(PERIOD) + 1)]
    return forecast.ActionMotion(walk(), first, FPS, contacts)


def key(owner="Walker", action="walk", matrix=(1.0,)):
    return forecast.ForecastKey(owner, action, (1.0, float(FRAMES)), matrix)


@pytest.fixture(scope="module")
def service():
    return forecast.ForecastService()


@pytest.fixture
def data(service):
    service.invalidate()
    return service.forecast(key(), motion)


def test_rows_and_messages_of_a_frame(data):
    assert data.period == pytest.approx(PERIOD) and data.period_source == "contacts"
    assert set(data.baked) == set(forecast.MODELS) and not data.failed
    offsets = np.array([4, 8, 12, 16, 20, 24])
    rows = list(forecast.MODELS) + [forecast.TRUTH]
    early = data.future(data.first + 5, rows, offsets)
    assert all("frames of history" in early.messages[m] for m in forecast.MODELS)
    assert early.poses[forecast.TRUTH].shape == (6, len(CANONICAL_JOINTS), 3)
    mid = data.future(data.first + 150, rows, offsets)
    assert not mid.messages and set(mid.errors) == set(forecast.MODELS)
    assert all(np.isfinite(e).all() and e.shape == (6,) for e in mid.errors.values())
    end = data.future(data.first + FRAMES - 1, rows, offsets)
    assert end.messages[forecast.TRUTH] == "no real future after the action's end"
    assert end.poses["deftnet"] is not None
    outside = data.future(data.first + FRAMES + 3, rows, offsets)
    assert all("outside the action" in m for m in outside.messages.values())
    assert all(p is None for p in outside.poses.values())


def test_truth_interpolates_the_action(data):
    offsets = np.array([5, 10])
    truth = data.truth(100, offsets)
    t = 100 + 10 * FPS / 25.0
    lo, w = int(np.floor(t)), t - np.floor(t)
    np.testing.assert_allclose(truth[1], (1 - w) * data.positions[lo] + w * data.positions[lo + 1])


def test_prediction_on_the_fly_is_the_predictors_and_cached(data, service):
    i = 160
    for model in forecast.MODELS:
        got = data.prediction(model, i).copy()
        expect = service.predictor().predict(data.positions[:i + 1], FPS, model,
                                             period=data.period, frames=data.frames,
                                             unit_to_mm=data.unit_to_mm).positions
        np.testing.assert_allclose(got, expect, atol=1e-3 * data.height)
        assert len(data.pending(model)) == FRAMES - data.need[model] - 1
    assert data.prediction("deftnet", data.need["deftnet"] - 1) is None


def test_bake_job_stopped_after_chunks_keeps_a_consistent_cache(data, service):
    job = service.bake_job(data, forecast.MODELS, chunk=16)
    total = sum(FRAMES - data.need[m] for m in forecast.MODELS)
    assert job.total == total and job.done == 0
    for _ in range(3):
        assert job.step()
    assert job.done == 48 and not job.finished
    assert job.cancelled_message() == f"Cancelled after 48 of {total} frames"
    first_model = forecast.MODELS[0]
    filled = ~np.isnan(data.baked[first_model][:, 0, 0, 0])
    assert filled.sum() == 48 and not np.isnan(data.baked[first_model][filled]).any()
    assert np.isnan(data.baked[first_model][~filled]).all()
    assert np.isnan(data.baked[forecast.MODELS[1]]).all()
    # the frames done are the predictor's, as if predicted one by one
    i = int(np.flatnonzero(filled)[-1])
    baked = data.baked[first_model][i].copy()
    data.baked[first_model][i] = np.nan
    np.testing.assert_allclose(data.prediction(first_model, i), baked, atol=1e-3 * data.height)
    # a new bake does only the rest
    rest = service.bake_job(data, forecast.MODELS, chunk=64)
    assert rest.total == total - 48
    seen = []
    assert rest.run(seen.append) == total - 48 and rest.finished and not rest.step()
    assert seen[-1] == total - 48 and all(b > a for a, b in zip(seen, seen[1:]))
    assert all(data.baked_fraction(m) == 1.0 for m in forecast.MODELS)
    assert service.bake_job(data, forecast.MODELS).total == 0


def test_a_bake_of_a_dropped_forecast_stops(data, service):
    job = service.bake_job(data, ["histrep"], chunk=8)
    assert job.step()
    service.invalidate("walk")
    assert not service.holds(data) and service.cached(key()) is None
    with pytest.raises(forecast.ForecastError, match="changed during the bake"):
        job.step()
    assert job.done == 8


def test_cache_keys_drop_what_is_stale(service):
    service.invalidate()
    a = service.forecast(key(), motion)
    assert service.forecast(key(), lambda: pytest.fail("read again")) is a
    moved = service.forecast(key(matrix=(2.0,)), motion)            # the armature moved
    assert moved is not a and service.cached(key()) is None          # one action per armature
    other = service.forecast(key(owner="Other", action="run"), motion)
    assert service.actions() == {"walk", "run"}
    service.invalidate("walk")
    assert service.actions() == {"run"}
    assert service.cached(key(owner="Other", action="run")) is other
    remapped = key()._replace(mapping=(("hips", "pelvis"),))
    assert service.forecast(remapped, motion) is not moved


def test_predictor_sessions_once_per_thread_count_and_override(service):
    p1 = service.predictor(1)
    assert service.predictor(1) is p1
    p2 = service.predictor(2)
    assert p2 is not p1 and p2.threads == 2
    service.forecast(key(), motion)
    only = Predictor(models=["histrep"])
    service.set_predictor(only)
    assert service.actions() == set() and service.predictor(4) is only
    data = service.forecast(key(), motion)
    assert data.failed == {"deftnet": "model 'deftnet' is not loaded"}
    shown = data.future(150, ["deftnet", "histrep"], np.array([5]))
    assert shown.messages == {"deftnet": "model 'deftnet' is not loaded"}
    service.set_predictor(None)
    assert service.predictor(1) is not only
    service.close()


def test_missing_models_are_a_forecast_error(tmp_path):
    with pytest.raises(forecast.ForecastError, match="model configuration not found"):
        forecast.ForecastService(str(tmp_path)).predictor()
    (tmp_path / "models.json").write_text(
        open(os.path.join(os.path.dirname(installed().__file__), "models", "models.json")).read())
    with pytest.raises(forecast.ForecastError, match="model file missing"):
        forecast.ForecastService(str(tmp_path)).forecast(key(), motion)


def test_without_contacts_the_period_is_estimated():
    service = forecast.ForecastService()
    data = service.forecast(key(), lambda: forecast.ActionMotion(walk(), 1, FPS))
    assert data.period_source.startswith("estimated")
    assert data.period == pytest.approx(PERIOD, rel=0.1)
