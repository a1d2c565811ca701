"""Body-invariant forecasting without Blender: the canonical body and back, model inputs that
do not depend on the performer's bones, and forecasts of the shipped models that keep the
performer's exact bone lengths and scale with the body.

A plain Python with numpy, onnxruntime and pytest runs it against the repository's package;
the Blender venvs against the installed extension.
"""
import numpy as np
import pytest

from helpers import installed
from test_forecast_core import FPS, PERIOD, walk

body = installed("core.body")
config = installed("core.config")
features = installed("core.features")
windows = installed("core.windows")
Predictor = installed("core.predict").Predictor
CANONICAL_JOINTS = installed("core.skeleton").CANONICAL_JOINTS

CFG = config.load_config()
CANONICAL = np.array(CFG["body"]["canonical_bone_mm"])


def yup_mm(world):
    return features.world_to_yup_mm(world, up_axis=2, unit_to_mm=1000.0)


def other_body(positions, factors, origin=None):
    """The same motion on bones ``factors`` times as long, the hips trajectory scaled by
    the legs' factor about ``origin`` (default: the first frame's hips)."""
    old = body.bone_lengths(positions)
    new = old * factors
    origin = positions[0, 0] if origin is None else origin
    return body.with_bone_lengths(positions, new, body.leg_length(new) / body.leg_length(old),
                                  origin)


def test_round_trip_through_the_canonical_body_is_exact():
    hist = yup_mm(walk())[None, :80]
    norm = body.body_norm(hist, CANONICAL)
    canon = norm.to_canonical(hist - hist[:, -1:, :1])
    lengths = np.linalg.norm(body.bone_vectors(canon), axis=-1)
    assert np.allclose(lengths, CANONICAL[None, None], atol=1e-9)
    back = norm.from_canonical(canon) + hist[:, -1:, :1]
    assert np.abs(back - hist).max() < 1e-9


@pytest.mark.parametrize("dual", [False, True])
def test_model_inputs_do_not_depend_on_the_performers_bones(dual):
    hist = yup_mm(walk())[None, :100]
    rng = np.random.default_rng(3)
    factors = rng.uniform(0.7, 1.3, len(CANONICAL_JOINTS))      # left and right differ too
    other = other_body(hist[0], factors)[None]
    shift = int(PERIOD * 25 / FPS) + 5 if dual else None
    a, fa = windows.model_inputs(hist, 50, shift, canonical_bones=CANONICAL)
    b, fb = windows.model_inputs(other, 50, shift, canonical_bones=CANONICAL)
    assert np.abs(a - b).max() < 1e-3                            # mm, float32 features
    assert np.allclose(fb.body.lengths, fa.body.lengths * factors)
    raw_a, _ = windows.model_inputs(hist, 50, shift)
    raw_b, _ = windows.model_inputs(other, 50, shift)
    assert np.abs(raw_a - raw_b).max() > 20.0                    # the body does change raw inputs


@pytest.fixture(scope="module")
def predictor():
    return Predictor()


def test_shipped_models_are_body_invariant(predictor):
    assert all(config.canonical_bones(predictor.config, m) is not None
               for m in predictor.config["models"])


@pytest.mark.parametrize("model", ["histrep", "deftnet"])
def test_forecasts_keep_the_performers_bones_and_scale_with_the_body(predictor, model):
    world = walk()[:120]
    tall = world * 1.2                          # every bone and the trajectory 1.2x about 0
    contacts = [int(round(k * PERIOD)) for k in range(4)]
    base = predictor.predict(world, FPS, model=model, contacts=contacts)
    big = predictor.predict(tall, FPS, model=model, contacts=contacts)
    lengths = body.bone_lengths(world)
    for pred, scale in ((base, 1.0), (big, 1.2)):
        got = np.linalg.norm(body.bone_vectors(pred.positions[0]), axis=-1)
        assert np.allclose(got, scale * lengths[None], rtol=1e-6, atol=1e-9)
    assert np.abs(big.positions - 1.2 * base.positions).max() < 1e-4   # metres


def test_model_inputs_do_not_depend_on_heading_or_place():
    """Heading rotation and translation need no augmentation: the model frame removes them."""
    hist = yup_mm(walk())[None, :100]
    a = np.radians(130.0)
    turn = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0], [-np.sin(a), 0.0, np.cos(a)]])
    moved = hist @ turn.T + np.array([2500.0, 40.0, -900.0])
    x, _ = windows.model_inputs(hist, 50, canonical_bones=CANONICAL)
    y, _ = windows.model_inputs(moved, 50, canonical_bones=CANONICAL)
    assert np.abs(x - y).max() < 1e-3
