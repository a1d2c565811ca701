"""The calibrated pose blend without Blender: the previous cycle's poses, the periodicity
score, the blend itself (the hips and the performer's bones kept), its weights' checks, the
shipped predictor applying it, and the script that fits it on validation clips."""
import json
import os
import shutil

import numpy as np
import pytest

from helpers import MOCAP, installed, load_script
from test_forecast_core import FPS, PERIOD, walk

pose_blend = installed("core.pose_blend")
body = installed("core.body")
features = installed("core.features")
predict = installed("core.predict")
config = installed("core.config")

MOCAP_MORE = os.path.join(os.path.dirname(MOCAP), "mocap_more")


def history(frames=90, cycle=28, seed=0):
    """(1, frames, 19, 3) mm: a pose sequence that repeats exactly every ``cycle`` frames,
    on hips that travel forward."""
    rng = np.random.default_rng(seed)
    one = rng.normal(0.0, 200.0, (cycle, 19, 3))
    one[:, 0] = 0.0
    one = body.with_bone_lengths(one, rng.uniform(80.0, 400.0, 19))     # fixed bones
    h = one[np.arange(frames) % cycle].copy()
    h += (np.arange(frames) * 50.0)[:, None, None] * np.array([1.0, 0.0, 0.0])
    return h[None]


def test_previous_cycle_steps_back_whole_cycles_into_the_history():
    n, cycle = 60, 7
    h = np.zeros((1, n, 19, 3))
    h[0, :, :, 0] = np.arange(n)[:, None]                       # each pose holds its frame index
    r = pose_blend.previous_cycle(h, [cycle], 20)
    t = np.arange(1, 21)
    expected = n - 1 + t - cycle * np.ceil(t / cycle)
    assert np.array_equal(r[0, :, 0, 0], expected)
    assert (r[0, :, 0, 0] <= n - 1).all() and (r[0, :, 0, 0] > n - 1 - cycle).all()


def test_periodicity_is_zero_for_repeating_motion_and_infinite_without_a_cycle():
    h = history()
    assert pose_blend.periodicity(h, [28])[0] == pytest.approx(0.0, abs=1e-9)
    assert pose_blend.periodicity(h, [27])[0] > 50.0            # the wrong cycle does not repeat
    assert np.isinf(pose_blend.periodicity(h, [85])[0])        # needs cycle + 10 frames
    assert np.isinf(pose_blend.periodicity(h, [0])[0])


def test_periodicity_bands_are_in_leg_lengths_so_a_larger_body_is_not_less_periodic():
    h = np.concatenate((history(), history()))                # two windows, cycles 27 and 28
    bones = body.bone_lengths(h)
    leg = body.leg_length(bones)[0]
    score = pose_blend.periodicity(h[:1], [27])[0]
    edges = [0.5 * score / leg, 2.0 * score / leg]
    assert list(pose_blend.periodicity_band(h, [27, 28], bones, edges)) == [1, 0]
    for s in (0.7, 1.4):                                        # the same motion, another size
        assert list(pose_blend.periodicity_band(s * h, [27, 28], s * bones, edges)) == [1, 0]
    assert list(pose_blend.periodicity_band(h, [85, 0], bones, edges)) == [2, 2]  # no cycle


def _forecast(h, frames=25, seed=1):
    """A forecast (1, frames, 19, 3) continuing ``h`` with its bone lengths, poses perturbed."""
    rng = np.random.default_rng(seed)
    f = h[:, -1:] + rng.normal(0.0, 80.0, (1, frames, 19, 3))
    f[:, :, 0] = h[:, -1:, 0] + np.arange(1, frames + 1)[None, :, None] * np.array([50.0, 0, 0])
    return body.with_bone_lengths(f, body.bone_lengths(h))


def test_blend_with_the_model_alone_is_the_forecast_and_weights_zero_hold_the_last_pose():
    h = history()
    bones = body.bone_lengths(h)
    f = _forecast(h)
    same = pose_blend.blend_pose(f, h, {"model": [1.0] * 25}, bones)
    assert np.abs(same - f).max() < 1e-9
    held = pose_blend.blend_pose(f, h, {"model": [0.0]}, bones)     # one weight carries on
    rel = lambda x: x - x[:, :, :1]
    assert np.abs(rel(held) - rel(h[:, -1:])).max() < 1e-9
    assert np.abs(held[:, :, 0] - f[:, :, 0]).max() == 0.0           # the model's hips


def test_blend_with_the_previous_cycle_replays_repeating_motion_and_keeps_the_bones():
    h = history()
    bones = body.bone_lengths(h)
    f = _forecast(h)
    w = {"bands_leg": [0.02], "model": [[0.0] * 25, [1.0] * 25],
         "previous_cycle": [[1.0] * 25, [0.0] * 25]}
    out = pose_blend.blend_pose(f, h, w, bones, cycle=[28])     # periodic: band 0, the cycle
    rel = lambda x: x - x[:, :, :1]
    true_future = history(90 + 25)[:, 90:]
    assert np.abs(rel(out) - rel(true_future)).max() < 1e-6
    off = pose_blend.blend_pose(f, h, w, bones, cycle=[27])     # not periodic: band 1, the model
    assert np.abs(off - f).max() < 1e-9
    mixed = dict(w, model=[[0.3] * 25, [0.6] * 25], previous_cycle=[[0.5] * 25, [0.2] * 25])
    for cycle in (28, 27):
        got = pose_blend.blend_pose(f, h, mixed, bones, cycle=[cycle])
        lengths = np.linalg.norm(body.bone_vectors(got), axis=-1)
        assert np.allclose(lengths, bones[None, None], rtol=1e-9, atol=1e-9)
    with pytest.raises(ValueError, match="needs the gait cycle"):
        pose_blend.blend_pose(f, h, w, bones)
    for s in (0.8, 1.3):                          # a body s times as large: s times the blend
        big = pose_blend.blend_pose(s * f, s * h, mixed, s * bones, cycle=[27])
        assert np.abs(big - s * pose_blend.blend_pose(f, h, mixed, bones, cycle=[27])).max() < 1e-6


@pytest.mark.parametrize("weights, message", [
    ({"model": []}, "finite weights"),
    ({"model": [1.0, float("nan")]}, "finite weights"),
    ({"model": [1.0], "bands_leg": [0.02], "previous_cycle": [0.0]}, "needs 2 rows"),
    ({"model": [[1.0], [1.0]], "bands_leg": [0.02]}, "needs previous_cycle"),
    ({"model": [[1.0], [1.0], [1.0]], "bands_leg": [0.04, 0.02],
      "previous_cycle": [[0.0], [0.0], [0.0]]}, "must increase"),
    ({"model": [[1.0], [1.0]], "bands_leg": [0.02], "previous_cycle": [[0.0]]}, "match"),
])
def test_unusable_weights_are_refused(weights, message):
    with pytest.raises(ValueError, match=message):
        pose_blend.check_weights(weights)


@pytest.fixture(scope="module")
def predictor():
    return predict.Predictor(threads=1)


def test_shipped_predictor_blends_the_networks_rollout(predictor):
    """The predictor's forecast is the blend of the network's own rollout (``pose_blend``
    False), with the performer's exact bones."""
    cfg = predictor.config["models"]["deftnet"]
    assert "pose_blend" in cfg                                  # the shipped DeFT-Net has one
    hist = features.world_to_yup_mm(walk(), up_axis=2, unit_to_mm=1000.0)[None, :120]
    cycle = int(round(PERIOD * 25 / FPS))
    shift = config.history_shift(cfg, cycle)
    need = predictor.frames_needed("deftnet", cycle)
    h = hist[:, -need:]
    bones = body.bone_lengths(h)
    blended = predictor.rollout_yup("deftnet", h, 25, [shift])
    alone = predict.Predictor(threads=1, models=["deftnet"],
                              pose_blend=False).rollout_yup("deftnet", h, 25, [shift])
    expected = pose_blend.blend_pose(alone, h, cfg["pose_blend"], bones,
                                     config.shift_cycle(cfg, [shift]))
    assert np.abs(blended - expected).max() < 1e-6
    assert np.abs(blended - alone).max() > 1.0                  # the blend does move the pose
    lengths = np.linalg.norm(body.bone_vectors(blended[0]), axis=-1)
    assert np.allclose(lengths, bones, rtol=1e-6)


def test_corrupt_blend_weights_are_reported_when_the_predictor_loads(tmp_path):
    src = config.load_config()["_dir"]
    for name in os.listdir(src):
        if name.endswith(".onnx") or name == "models.json":
            shutil.copy(os.path.join(src, name), tmp_path / name)
    cfg = json.loads((tmp_path / "models.json").read_text())
    cfg["models"]["deftnet"]["pose_blend"]["model"] = [[1.0]]
    (tmp_path / "models.json").write_text(json.dumps(cfg))
    with pytest.raises(predict.PredictError, match="models.json, deftnet: pose_blend.model"):
        predict.Predictor(str(tmp_path), models=["deftnet"])


VALIDATION_CLIPS = (os.path.join(MOCAP_MORE, "cmu_cc", "006_11.bvh"),
                    os.path.join(MOCAP, "bandai_namco", "dataset-2_walk_exhausted_012.bvh"))


@pytest.mark.skipif(not all(os.path.isfile(p) for p in VALIDATION_CLIPS),
                    reason="shared mocap not found")
def test_fit_script_fits_scores_and_writes_a_models_json(tmp_path):
    """On a validation person's clip and a validation style's: weights of the right shape
    per model, every group scored before and after, the rule applied, and a models.json
    whose kept entries the predictor accepts; the model directory's own file is refused."""
    data = tmp_path / "data"
    data.mkdir()
    for p in VALIDATION_CLIPS:
        shutil.copy(p, data / os.path.basename(p))
    fit = load_script("training/fit_pose_blend")
    out, report = tmp_path / "models.json", tmp_path / "fit.json"
    rep = fit.main(["--data", str(data), "--model-dir", config.load_config()["_dir"],
                    "--out", str(out), "--report", str(report), "--stride", "6",
                    "--threads", "1"])
    assert json.loads(report.read_text()) == json.loads(json.dumps(rep))
    assert {"cmu06 original", "styles original", "styles retimed"} <= set(rep["windows"])
    written = json.loads(out.read_text())
    for m, r in rep["models"].items():
        w = r["weights"]
        rows = len(w.get("bands_leg", [])) + 1
        assert np.shape(w["model"]) == ((rows, 25) if m == "deftnet" else (25,))
        assert ("previous_cycle" in w) == (m == "deftnet")
        scored = r["scores (mean world, mean root-relative, frame 1 world)"]
        assert set(scored) == {k for k, v in rep["windows"].items() if v}
        worse = [k for k, v in scored.items()
                 if v["blended"][0] > v["model_alone"][0] or v["blended"][1] > v["model_alone"][1]]
        assert r["kept"] == (not r["failed"]) and (not worse or not r["kept"])
        assert ("pose_blend" in written["models"][m]) == r["kept"]
    for m in written["models"]:
        if "pose_blend" in written["models"][m]:
            pose_blend.check_weights(written["models"][m]["pose_blend"])
    with pytest.raises(SystemExit):
        fit.main(["--data", str(data), "--model-dir", config.load_config()["_dir"],
                  "--out", os.path.join(config.load_config()["_dir"], "models.json")])


TEST_CLIP = os.path.join(MOCAP, "bandai_namco", "dataset-2_walk_youthful_003.bvh")


@pytest.mark.skipif(not os.path.isfile(TEST_CLIP), reason="shared mocap not found")
def test_evaluate_scores_the_blend_or_the_network_alone(tmp_path):
    """evaluate.py scores the shipped forecast (blended) by default and the network alone
    with --no-pose-blend, on the same windows, and its report says which."""
    shutil.copy(TEST_CLIP, tmp_path / os.path.basename(TEST_CLIP))
    evaluate = load_script("evaluate")
    common = ["--data", str(tmp_path), "--all-files", "--threads", "1", "--stride", "4",
              "--models", "histrep,deftnet"]
    shipped, alone = evaluate.main(common), evaluate.main(common + ["--no-pose-blend"])
    assert shipped["pose_blend"] is True and alone["pose_blend"] is False
    assert shipped["windows"] == alone["windows"] > 0
    assert shipped["mpjpe_mm"]["histrep"] == alone["mpjpe_mm"]["histrep"]      # no blend
    d, n = np.array(shipped["mpjpe_mm"]["deftnet"]), np.array(alone["mpjpe_mm"]["deftnet"])
    assert abs(d[0] - n[0]) < 0.2 and np.abs(d - n).max() > 0.5


@pytest.mark.skipif(not all(os.path.isfile(p) for p in VALIDATION_CLIPS),
                    reason="shared mocap not found")
def test_fit_script_never_writes_over_its_inputs(tmp_path):
    """--out or --report naming the model directory's models.json or a model file, or the
    two naming one file, stop in one line before any work, and every input is unchanged."""
    models = tmp_path / "models"
    models.mkdir()
    src = config.load_config()["_dir"]
    for name in os.listdir(src):
        if name.endswith(".onnx") or name == "models.json":
            shutil.copy(os.path.join(src, name), models / name)
    data = tmp_path / "data"
    data.mkdir()
    shutil.copy(VALIDATION_CLIPS[1], data / os.path.basename(VALIDATION_CLIPS[1]))
    before = {p.name: p.read_bytes() for p in models.iterdir()}
    fit = load_script("training/fit_pose_blend")
    common = ["--data", str(data), "--model-dir", str(models), "--stride", "8"]
    for extra in (["--out", str(tmp_path / "new.json"), "--report", str(models / "models.json")],
                  ["--out", str(models / "deftnet.onnx")],
                  ["--out", str(tmp_path / "same.json"), "--report", str(tmp_path / "same.json")]):
        with pytest.raises(SystemExit) as exc:
            fit.main(common + extra)
        assert exc.value.code != 0 and "\n" not in str(exc.value.code)
    assert {p.name: p.read_bytes() for p in models.iterdir()} == before
    assert not (tmp_path / "new.json").exists() and not (tmp_path / "same.json").exists()


def test_a_models_json_without_its_constants_is_refused_in_one_line(tmp_path):
    (tmp_path / "models.json").write_text(json.dumps({"models": {}, "windows": 3}))
    with pytest.raises(config.ModelConfigError, match="lacks fps, joints, input_frames"):
        config.load_config(str(tmp_path))
    (tmp_path / "models.json").write_text("[1, 2]")
    with pytest.raises(config.ModelConfigError, match="has no models"):
        config.load_config(str(tmp_path))
