"""Predictors of the installed extension: ONNX sessions, inputs, rollout, errors, accuracy."""
import json
import os
import shutil

import numpy as np
import pytest

from helpers import MOCAP, installed, load_script, repository, write_cmu_original_bvh

predict = installed("core.predict")
features = installed("core.features")
windows = installed("core.windows")
skeleton = installed("core.skeleton")
bvh = installed("core.bvh")
mocap = repository("core.mocap")
h36m = repository("core.h36m")
h36m_layout = installed("core.h36m_layout")
anchors = repository("core.anchors")
dct = installed("core.dct")
metrics = installed("core.metrics")
config = installed("core.config")

TEST_CLIP = os.path.join(MOCAP, "bandai_namco", "dataset-2_walk_youthful_003.bvh")  # test split
needs_mocap = pytest.mark.skipif(not os.path.isfile(TEST_CLIP), reason="shared mocap not found")


@pytest.fixture(scope="module")
def predictor():
    return predict.Predictor(threads=1)


@pytest.fixture(scope="module")
def clip_world():
    """World positions (Z up, metres, as Blender gives them) of a held-out test clip."""
    if not os.path.isfile(TEST_CLIP):
        pytest.skip("shared mocap not found")
    m = bvh.read_bvh(TEST_CLIP)
    yup_cm = features.canonical_positions(m)
    zup_m = np.stack((yup_cm[..., 0], -yup_cm[..., 2], yup_cm[..., 1]), -1) / 100.0
    return zup_m, m.fps


def test_sessions_load_with_expected_shapes(predictor):
    cfg = predictor.config
    assert set(predictor.sessions) == {"histrep", "deftnet"}
    j3 = 3 * len(cfg["joints"])
    for name, d_in in (("histrep", j3), ("deftnet", 2 * j3)):
        sess = predictor.sessions[name]
        shape = sess.get_inputs()[0].shape
        assert shape[1:] == [cfg["input_frames"], d_in]
        y = predictor.run(name, np.zeros((3, cfg["input_frames"], d_in), np.float32))
        assert y.shape == (3, cfg["output_frames"], j3)
    assert tuple(cfg["joints"]) == skeleton.CANONICAL_JOINTS
    assert predictor.ort_version == predict.onnxruntime_version()


def test_model_files_are_small():
    for f in ("histrep.onnx", "deftnet.onnx"):
        assert os.path.getsize(os.path.join(config.MODELS_DIR, f)) < 10 * 2 ** 20


@needs_mocap
def test_predict_shapes_info_and_continuity(predictor, clip_world):
    world, fps = clip_world
    hist = world[:150]
    for model in ("histrep", "deftnet"):
        p = predictor.predict(hist, fps, model, period=33)
        assert p.positions.shape == (25, 19, 3)
        assert np.allclose(p.times, np.arange(1, 26) / 25.0)
        # continuity: the first predicted pose is one 40 ms step from the last observed one
        step = np.linalg.norm(p.positions[0] - hist[-1], axis=-1).mean()
        assert step < 0.08, (model, step)
        assert np.isfinite(p.positions).all()
    assert p.info["period_source"] == "given" and p.info["shift"] >= 5


@needs_mocap
def test_rollout_first_pass_is_the_ten_frame_prediction(predictor, clip_world):
    """The network's rollout (a model's pose blend, test_pose_blend_core, set aside)."""
    network = predict.Predictor(threads=1, pose_blend=False)
    world, fps = clip_world
    yup = features.world_to_yup_mm(features.resample(world, fps, 25.0), 2, 1000.0)[None, :100]
    for model, shift in (("histrep", None), ("deftnet", 30)):
        bones = config.canonical_bones(predictor.config, model)
        x, frame = windows.model_inputs(yup, 50, shift, canonical_bones=bones)
        ten_yup = frame.model_to_yup(frame.denormalise(features.unflatten(predictor.run(model, x))))
        roll = network.rollout_yup(model, yup, 25, shift)
        assert roll.shape == (1, 25, 19, 3)
        assert np.abs(roll[:, :10] - ten_yup).max() < 1e-3


@needs_mocap
def test_period_estimated_without_contacts(predictor, clip_world):
    world, fps = clip_world
    p = predictor.predict(world[:200], fps, "deftnet")
    assert p.info["period_source"].startswith("estimated")
    assert 18 < p.info["period"] < 40          # a walking cycle at 25 fps
    c = predictor.predict(world[:200], fps, "deftnet", contacts=[10, 43, 76, 109])
    assert c.info["period_source"] == "contacts" and abs(c.info["period"] - 33 * 25 / fps) < 1e-9


@needs_mocap
def test_learned_models_beat_zero_velocity_on_held_out_clip(predictor):
    clip = mocap.load_bvh_clip(TEST_CLIP)
    shift = predictor.shift_for("deftnet", clip.period)
    need = 50 + shift
    ends = mocap.window_ends(len(clip.positions), need, 25, stride=4)
    assert len(ends) >= 5
    hist = clip.positions[ends[:, None] - need + 1 + np.arange(need)]
    gt = clip.positions[ends[:, None] + 1 + np.arange(25)]
    zero = metrics.mpjpe_per_frame(np.repeat(hist[:, -1:], 25, 1), gt)
    hr = metrics.mpjpe_per_frame(predictor.rollout_yup("histrep", hist[:, -50:], 25), gt)
    dn = metrics.mpjpe_per_frame(predictor.rollout_yup("deftnet", hist, 25, shift), gt)
    assert (hr < zero).all() and (dn < zero).all()
    assert hr.mean() < 0.5 * zero.mean() and dn.mean() < 0.5 * zero.mean()


@needs_mocap
def test_predict_action_matches_single_predictions(predictor, clip_world):
    world, fps = clip_world
    at, batch = predictor.predict_action(world, fps, "deftnet", at=[120, 150], period=33)
    one = predictor.predict(world[:151], fps, "deftnet", period=33)
    assert list(at) == [120, 150]
    assert np.abs(batch.positions[1] - one.positions).max() < 1e-4


def test_history_too_short_says_how_many_frames(predictor):
    hist = np.zeros((40, 19, 3))
    hist[:, :, 2] = np.linspace(0, 1, 19)
    with pytest.raises(windows.HistoryError, match=r"needs 50 frames"):
        predictor.predict(hist, 25.0, "histrep")
    with pytest.raises(windows.HistoryError, match=r"needs 85 frames at 25 fps"):
        predictor.predict(np.zeros((60, 19, 3)), 25.0, "deftnet", period=30)


def test_dual_window_offset_sets_the_history_and_refuses_too_short_cycles(tmp_path):
    """A DeFT-Net whose second window ends T frames after one cycle back (offset -10, the
    previous_cycle base) needs 50 + cycle - 10 frames, and no cycle of 10 frames or fewer."""
    with open(os.path.join(config.MODELS_DIR, "models.json"), encoding="utf-8") as fh:
        cfg = json.load(fh)
    cfg["models"]["deftnet"]["offset"] = -10
    (tmp_path / "models.json").write_text(json.dumps(cfg), encoding="utf-8")
    os.symlink(os.path.join(config.MODELS_DIR, "deftnet.onnx"), tmp_path / "deftnet.onnx")
    p = predict.Predictor(str(tmp_path), models=["deftnet"])
    assert p.frames_needed("deftnet", 30) == 70
    with pytest.raises(windows.HistoryError, match=r"needs 70 frames at 25 fps"):
        p.predict(np.zeros((60, 19, 3)), 25.0, "deftnet", period=30)
    with pytest.raises(predict.PredictError, match=r"cycle of 10.0 frames is too short.*11"):
        p.shift_for("deftnet", 10)
    assert p.shift_for("deftnet", 11) == 1


def test_evaluate_windows_do_not_depend_on_the_dual_window_offset():
    """Every release is scored on the windows of 50 frames + one cycle + 5 of history: a
    DeFT-Net with a shorter offset gets its own shift on the same windows, one with a longer
    offset longer windows, and a cycle too short for the offset leaves the clip out."""
    evaluate = load_script("evaluate")
    cfg = config.load_config()
    models = ("histrep", "deftnet")
    assert evaluate.shifts_for(models, cfg, 30.2) == (85, 35)
    assert evaluate.shifts_for(("histrep",), cfg, 30.2) == (50, None)
    short = dict(cfg, models=dict(cfg["models"], deftnet=dict(cfg["models"]["deftnet"],
                                                              offset=-10)))
    assert evaluate.shifts_for(models, short, 30.2) == (85, 20)
    assert evaluate.shifts_for(models, short, 10.0) == (None, None)
    long = dict(cfg, models=dict(cfg["models"], deftnet=dict(cfg["models"]["deftnet"],
                                                             offset=12)))
    assert evaluate.shifts_for(models, long, 30.2) == (92, 42)
    assert evaluate.shifts_for(models, cfg, float("nan")) == (None, None)


def test_nan_input_is_reported(predictor):
    hist = np.random.default_rng(0).normal(size=(60, 19, 3))
    hist[5, 3, 1] = np.nan
    with pytest.raises(predict.PredictError, match="NaN"):
        predictor.predict(hist, 25.0, "histrep")


def test_unmappable_rig_names_missing_joints():
    names = ["Hips", "Spine", "Spine1", "Neck", "LeftArm", "LeftForeArm", "LeftHand",
             "RightArm", "RightForeArm", "RightHand", "LeftUpLeg", "LeftLeg", "LeftFoot",
             "RightUpLeg", "RightLeg", "RightFoot"]
    with pytest.raises(skeleton.MappingError, match=r"head.*toe_l.*toe_r"):
        skeleton.map_bones(names)


def test_missing_and_corrupt_model_files(tmp_path):
    shutil.copy(os.path.join(config.MODELS_DIR, "models.json"), tmp_path / "models.json")
    with pytest.raises(predict.PredictError, match="model file missing"):
        predict.Predictor(str(tmp_path))
    (tmp_path / "histrep.onnx").write_bytes(b"not an onnx file")
    with pytest.raises(predict.PredictError, match="corrupt"):
        predict.Predictor(str(tmp_path), models=["histrep"])
    with pytest.raises(config.ModelConfigError, match="not found"):
        predict.Predictor(str(tmp_path / "nowhere"))


def test_old_onnxruntime_is_reported_with_its_version():
    version = predict.onnxruntime_version()
    assert version
    with pytest.raises(predict.PredictError, match=rf"onnxruntime {version} is too old"):
        predict._import_ort("999.0")


def test_features_round_trip_and_reference_frame():
    rng = np.random.default_rng(3)
    pose = np.zeros((19, 3))
    j = {n: i for i, n in enumerate(skeleton.CANONICAL_JOINTS)}
    pose[j["hip_l"]], pose[j["hip_r"]] = [0.1, 0, 0.9], [-0.1, 0, 0.9]    # faces -Y in Z-up
    pose[j["shoulder_l"]], pose[j["shoulder_r"]] = [0.2, 0, 1.4], [-0.2, 0, 1.4]
    pose[j["hips"]] = [0.0, 0.0, 0.95]
    world = pose[None] + rng.normal(scale=0.01, size=(30, 19, 3))
    world[-1] = pose + [1.0, 2.0, 0.0]
    frame = features.model_frame(world[-1], up_axis=2, unit_to_mm=1000.0)
    model = frame.to_model(world)
    assert np.abs(model[-1, j["hips"]]).max() < 1e-9
    across = model[-1, j["hip_l"]] - model[-1, j["hip_r"]]
    assert across[0] > 0 and abs(across[2]) < 1e-9          # left is +X, so forward is +Z
    assert np.abs(frame.to_world(model) - world).max() < 1e-12


def test_resample_to_model_rate_is_end_aligned():
    x = np.arange(61, dtype=float)[:, None]                 # 1 s at 60 fps
    y = features.resample(x, 60.0, 25.0)
    assert len(y) == 26 and y[-1, 0] == 60 and np.allclose(np.diff(y[:, 0]), 2.4)


def test_dct_is_orthonormal():
    c = dct.dct_matrix(20)
    assert np.allclose(c @ c.T, np.eye(20)) and np.allclose(dct.idct_matrix(20), c.T)


@needs_mocap
def test_bvh_reader_position_channel_conventions():
    m = bvh.read_bvh(os.path.join(MOCAP, "bandai_namco", "dataset-2_walk_normal_001.bvh"))
    assert m.fps == 30.0 and m.num_frames == 273
    pos = features.canonical_positions(m)
    thigh = np.linalg.norm(pos[:, 12] - pos[:, 11], axis=-1)     # hip_l -> knee_l
    assert abs(thigh.mean() - 39.0811) < 0.1 and thigh.std() < 0.1   # OFFSET, not doubled
    c = bvh.read_bvh(os.path.join(MOCAP, "cmu_cc", "007_01.bvh"))
    assert c.fps == 60.0 and len(c.bone_names) == 101
    hips = features.canonical_positions(c)[:, 0]
    assert 90 < hips[:, 1].mean() < 115                        # root channels added to OFFSET


def _write_h36m(root, subject, action, sub, frames, seed):
    rng = np.random.default_rng(seed)
    rows = np.zeros((frames, 99))
    t = np.arange(frames) / 50.0
    rows[:, 3:] = 0.3 * np.sin(2 * np.pi * t[:, None] + rng.uniform(0, 6, 96))
    rows[:, :3] = rng.normal(scale=100.0, size=3)
    d = root / subject
    d.mkdir(parents=True, exist_ok=True)
    np.savetxt(d / f"{action}_{sub}.txt", rows, delimiter=",", fmt="%.7f")
    return rows


def test_h36m_reader_fk_and_test_windows(tmp_path):
    sk_path = os.path.join(os.path.dirname(MOCAP), "h36m_skeleton.json")
    if not os.path.isfile(sk_path):
        pytest.skip("h36m_skeleton.json not found")
    sk = h36m.load_skeleton(sk_path)
    rows = _write_h36m(tmp_path, "S5", "walking", 1, 700, 0)
    _write_h36m(tmp_path, "S5", "walking", 2, 800, 1)
    files = h36m.list_files(str(tmp_path), ["S5"])
    assert set(files) == {("S5", "walking", 1), ("S5", "walking", 2)}
    back = h36m.read_expmap(files[("S5", "walking", 1)])
    assert back.shape == (700, 99) and np.allclose(back, rows, atol=1e-6)
    pos = h36m.forward_kinematics(back[::2], sk)
    assert pos.shape == (350, 32, 3)
    assert np.abs(pos[:, [0, 1, 6, 11]] - pos[:1, [0, 1, 6, 11]]).max() < 1e-3  # fixed joints
    assert h36m_layout.joints22(pos).shape == (350, 22, 3)
    full = h36m_layout.rebuild32(h36m_layout.joints22(pos), pos)
    assert np.allclose(full[:, 16], full[:, 13]) and np.allclose(full[:, 31], full[:, 30])
    s1, s2 = h36m.test_indices_256(350, 400)
    assert len(s1) == len(s2) == 128 and s1.min() >= 16 and s1.max() < 200
    assert np.array_equal(s1, h36m.test_indices_256(350, 400)[0])      # fresh seed each call
    from_motion = installed("core.motion").joint_positions(h36m.to_motion(back, sk))
    assert np.abs(from_motion - h36m.forward_kinematics(back, sk)).max() < 1e-2


def _skeleton_path():
    path = os.path.join(os.path.dirname(MOCAP), "h36m_skeleton.json")
    if not os.path.isfile(path):
        pytest.skip("h36m_skeleton.json not found")
    return path


def test_h36m_layout_matches_the_skeleton_file():
    sk = h36m.load_skeleton(_skeleton_path())
    assert list(h36m_layout.USED) == sk["joints_used_22"]
    assert [sk["names"][i] for i in h36m_layout.USED] == list(h36m_layout.JOINTS)
    assert list(h36m_layout.FIXED) == sk["joints_fixed_after_root_zeroing"]
    assert h36m_layout.DUPLICATES == {int(k): v for k, v in sk["joints_duplicated"].items()}
    assert h36m.split_for(["walkingtogether", "walking"])["validation"] == ["S1"]   # C.3
    assert h36m.split_for(h36m.ACTIONS) == {k: sk["split"][k] for k in ("train", "validation",
                                                                         "test")}   # A.6


def test_32_joint_metric_hand_computed_on_fk_of_written_files(tmp_path):
    sk = h36m.load_skeleton(_skeleton_path())
    rows = _write_h36m(tmp_path, "S5", "walking", 1, 400, 3)
    gt32 = h36m.forward_kinematics(h36m.read_expmap(tmp_path / "S5" / "walking_1.txt")[::2],
                                   sk).astype(np.float64)
    gt32 = np.stack([gt32[e + 1:e + 11] for e in (60, 90, 120)])          # (3, 10, 32, 3)
    assert np.abs(gt32[..., 13, :] - gt32[..., 24, :]).max() < 1e-3 and rows.shape[1] == 99
    exact = h36m_layout.joints22(gt32)
    assert np.abs(metrics.mpjpe32_per_window(exact, gt32)).max() < 1e-9
    for joint32, copies in ((19, 2), (14, 1), (13, 3)):  # LeftHand (+20), Head, Neck (+16, +24)
        pred = exact.copy()
        pred[..., h36m_layout.USED.index(joint32), :] += [3.0, 0.0, 4.0]       # 5 mm off
        err = metrics.mpjpe32_per_window(pred, gt32)
        assert err.shape == (3, 10) and np.allclose(err, 5.0 * copies / 32.0)
        e22 = np.linalg.norm(pred - exact, axis=-1)
        assert np.allclose(e22 @ h36m_layout.weights32(), err)           # training's form
    pred = exact + np.random.default_rng(0).normal(size=exact.shape)
    full = gt32.copy()
    full[..., list(h36m_layout.USED), :] = pred
    for dup, src in h36m_layout.DUPLICATES.items():
        full[..., dup, :] = pred[..., h36m_layout.USED.index(src), :]
    by_hand = np.linalg.norm(full - gt32, axis=-1).sum(axis=-1) / 32.0
    assert np.allclose(metrics.mpjpe32_per_window(pred, gt32), by_hand)


def test_evaluate_h36m_22_joint_model_dir_reports_the_32_joint_metric(tmp_path, capsys):
    """A model dir for the H3.6M 22 joints (baselines only: no torch here) is scored the
    paper's way; zero velocity matches a direct 32-joint computation on the same windows."""
    sk_path = _skeleton_path()
    sk = h36m.load_skeleton(sk_path)
    data = tmp_path / "h36m"
    rows = [_write_h36m(data, "S5", "walking", sub, 900 + 100 * sub, sub) for sub in (1, 2)]
    _write_h36m(data, "S5", "eating", 1, 900, 5)                 # not a trained action
    _write_h36m(data, "S5", "eating", 2, 900, 6)
    cfg = config.load_config()
    cfg.pop("_dir")
    cfg.update(skeleton="h36m22", joints=list(h36m_layout.JOINTS),
               split=dict(h36m.split_for(["walking"]), actions=["walking"]))
    (tmp_path / "models").mkdir()
    (tmp_path / "models" / "models.json").write_text(json.dumps(cfg))
    rep = load_script("evaluate").main(["--data", str(data), "--format", "h36m", "--skeleton", sk_path,
                                 "--model-dir", str(tmp_path / "models"),
                                 "--models", "zero_velocity,constant_velocity"])
    assert rep["skeleton"] == "h36m22" and rep["metric"].startswith("the paper's 32-joint")
    assert "paper's protocol" in rep["protocol"] and "32-joint metric" in rep["protocol"]
    assert rep["windows"] == 256 and set(rep["mpjpe_mm_per_action"]) == {"walking"}
    assert "mpjpe_root_relative_mm" not in rep
    assert "the paper's 32-joint MPJPE" in capsys.readouterr().out
    pos = [h36m.forward_kinematics(r[::2], sk).astype(np.float64) for r in rows]
    starts = h36m.test_indices_256(len(pos[0]), len(pos[1]))
    errs = []
    for p, s in zip(pos, starts):
        ends = s + 49
        fut = p[ends[:, None] + 1 + np.arange(25)]
        errs.append(np.linalg.norm(fut - p[ends][:, None], axis=-1).mean(axis=-1))
    assert np.allclose(rep["mpjpe_mm"]["zero_velocity"], np.concatenate(errs).mean(0),
                       atol=1e-3)
    cv = rep["mpjpe_mm"]["constant_velocity"]
    assert len(cv) == 25 and cv[0] < rep["mpjpe_mm"]["zero_velocity"][0]


def test_anchor_csv_reader(tmp_path):
    path = tmp_path / "anchors.csv"
    path.write_text("File,Period,mp4,mp4_2,Start Frame,f1,f2\n"
                    "walking1_s5.txt,72.5,a.mp4,b.mp4,0,101,173,\n"
                    "walkingtogether2_s5.txt,81,c.mp4,d.mp4,0,90,171\n")
    table = anchors.read_anchors(str(path))
    assert table["walking1_s5.txt"] == (72, [0, 101, 173])
    assert table[anchors.anchor_key("S5", "walkingtogether", 2)] == (81, [0, 90, 171])


def test_evaluate_script_h36m_protocol_on_written_files(tmp_path, capsys):
    """scripts/evaluate.py end to end on exp-map files we write: 256-window protocol, JSON;
    the shipped (canonical-joint) models are labelled as not the paper's 32-joint metric."""
    sk_path = os.path.join(os.path.dirname(MOCAP), "h36m_skeleton.json")
    if not os.path.isfile(sk_path):
        pytest.skip("h36m_skeleton.json not found")
    for sub in (1, 2):
        rng = np.random.default_rng(sub)
        t = np.arange(1400) / 50.0
        rows = np.zeros((1400, 99))
        rows[:, 3:] = 0.3 * np.sin(2 * np.pi * t[:, None] / 1.1 + rng.uniform(0, 6, 96))
        (tmp_path / "S5").mkdir(exist_ok=True)
        np.savetxt(tmp_path / "S5" / f"walking_{sub}.txt", rows, delimiter=",", fmt="%.6f")
    frames = ",".join(str(55 * k) for k in range(25))
    (tmp_path / "anchors.csv").write_text(
        "File,Period,mp4,mp4,Start\n"
        f"walking1_s5.txt,55,a,b,{frames}\nwalking2_s5.txt,55,a,b,{frames}\n")
    module = load_script("evaluate")
    report = tmp_path / "r.json"
    module.main(["--data", str(tmp_path), "--format", "h36m", "--skeleton", sk_path,
                 "--anchors", str(tmp_path / "anchors.csv"), "--both", "--report", str(report),
                 "--threads", "1"])
    out = json.loads(report.read_text())
    for variant in ("original", "retimed"):
        r = out[variant]
        assert r["frames"] == list(range(1, 26)) and r["fps"] == 25.0
        assert 200 <= r["windows"] <= 256                   # 128 + 128 minus dropped starts
        assert set(r["mpjpe_mm"]) == {"zero_velocity", "constant_velocity", "histrep", "deftnet"}
        assert all(len(v) == 25 for v in r["mpjpe_mm"].values())
        assert r["skeleton"] == "canonical19"
        for field in ("metric", "protocol"):
            assert "19 canonical joints" in r[field], r[field]
            assert "NOT the paper's 32-joint metric" in r[field], r[field]
    assert out["original"]["clips"][0]["period"] == 27.5    # 55 raw 50 Hz frames
    titles = [ln for ln in capsys.readouterr().out.splitlines() if ln.startswith("**")]
    assert titles and all("19-canonical-joint" in t and "NOT the paper's 32-joint" in t
                          for t in titles), titles


@needs_mocap
def test_evaluate_refuses_clips_too_short_for_any_window(tmp_path):
    """A 3.6 s clip has HistRep windows but none with DeFT-Net's longer history: a clear
    error instead of an empty table."""
    import shutil
    shutil.copy(os.path.join(MOCAP, "cmu_cc", "003_01.bvh"), tmp_path / "short.bvh")
    evaluate = load_script("evaluate")
    common = ["--data", str(tmp_path), "--format", "bvh", "--all-files", "--threads", "1"]
    rep = evaluate.main(common + ["--models", "constant_velocity,histrep"])
    assert rep["windows"] > 0 and len(rep["mpjpe_mm"]["histrep"]) == 25
    with pytest.raises(SystemExit) as exc:
        evaluate.main(common + ["--models", "histrep,deftnet"])
    assert "no original window" in str(exc.value) and "drop deftnet" in str(exc.value)


@needs_mocap
def test_evaluate_scores_groups_and_the_generalisation_gap_world_and_root_relative(tmp_path):
    """A held-out person's walk and a held-out style's walk: each group of ``split.groups``
    is scored on its own, and the gap is the people's error at 400 ms over the styles', in
    the world and root-relative; with fewer than 10 frames there is no gap to report."""
    person, style = "cmu_cc/003_01.bvh", "bandai_namco/dataset-1_walk_proud_001.bvh"
    for rel in (person, style):
        shutil.copy(os.path.join(MOCAP, rel), tmp_path / os.path.basename(rel))
    evaluate = load_script("evaluate")
    common = ["--data", str(tmp_path), "--format", "bvh", "--all-files", "--threads", "1",
              "--models", "zero_velocity,constant_velocity"]
    rep = evaluate.main(common)
    groups = rep["groups"]
    assert {"cmu03", "held_out_people_walking", "bandai_namco",
            "bandai_namco_walking"} <= set(groups), sorted(groups)
    assert "cmu05" not in groups
    windows = {c["clip"]: c["windows"] for c in rep["clips"]}
    assert groups["held_out_people_walking"]["windows"] == windows["003_01.bvh"] > 0
    assert groups["bandai_namco_walking"]["windows"] == windows[os.path.basename(style)] > 0
    people, styles = groups["held_out_people_walking"], groups["bandai_namco_walking"]
    for key, gap in (("mpjpe_mm", rep["generalisation_gap_400ms"]),
                     ("mpjpe_root_relative_mm", rep["generalisation_gap_400ms_root_relative"])):
        assert set(gap) == {"zero_velocity", "constant_velocity"}
        for m, g in gap.items():
            assert g == round(people[key][m][9] / styles[key][m][9], 3) > 0
    assert (rep["generalisation_gap_400ms"]["zero_velocity"]
            != rep["generalisation_gap_400ms_root_relative"]["zero_velocity"])
    short = evaluate.main(common + ["--frames", "5"])
    assert short["generalisation_gap_400ms"] == short["generalisation_gap_400ms_root_relative"] == {}
    assert len(short["groups"]["held_out_people_walking"]["mpjpe_mm"]["zero_velocity"]) == 5


@needs_mocap
def test_evaluate_maps_cmu_original_naming_and_takes_a_mapping(tmp_path):
    """A clip renamed to CMU's original joint names scores exactly as under its own names,
    mapped from structure or with ``--mapping``; a preset that does not fit skips the clip."""
    source = os.path.join(MOCAP, "cmu_cc", "003_01.bvh")
    (tmp_path / "a").mkdir()
    (tmp_path / "b").mkdir()
    write_cmu_original_bvh(source, tmp_path / "a" / "renamed.bvh")
    shutil.copy(source, tmp_path / "b" / "original.bvh")
    evaluate = load_script("evaluate")
    common = ["--format", "bvh", "--all-files", "--threads", "1", "--models",
              "constant_velocity"]
    presets = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                           "deftnet_addon", "presets")
    original = evaluate.main(common + ["--data", str(tmp_path / "b")])
    renamed = evaluate.main(common + ["--data", str(tmp_path / "a")])
    preset = evaluate.main(common + ["--data", str(tmp_path / "a"), "--mapping",
                                     os.path.join(presets, "cmu_original.json")])
    assert original["windows"] > 0
    assert renamed["mpjpe_mm"] == original["mpjpe_mm"] == preset["mpjpe_mm"]
    assert "cmu_original.json" in preset["protocol"]
    with pytest.raises(SystemExit, match="no original window"):
        evaluate.main(common + ["--data", str(tmp_path / "a"), "--mapping",
                                os.path.join(presets, "smpl.json")])


@needs_mocap
def test_retarget_body_keeps_directions_and_scales_the_bones():
    """``evaluate.py``'s new bodies: every bone keeps its direction and gets the captured
    body's length times the variant's factor (only the named bones change), the hips
    trajectory follows the legs; a rig variant slides the joint along its chain."""
    from deftnet_addon.core import body
    from deftnet_addon.core.config import load_config
    from deftnet_addon.core.skeleton import CANONICAL_JOINTS
    evaluate = load_script("evaluate")
    clip = evaluate.load_clip(os.path.join(MOCAP, "cmu_cc", "003_01.bvh"), load_config(), False)
    p = clip.positions
    unit = lambda q: body.bone_vectors(q)[:, 1:] / np.linalg.norm(
        body.bone_vectors(q)[:, 1:], axis=-1, keepdims=True)
    legs = {"knee_l", "ankle_l", "knee_r", "ankle_r"}
    for variant, factor, height in (("tall", lambda n: 1.15, 1.15),
                                    ("long_legged", lambda n: 1.2 if n in legs else 1.0, None)):
        q, h = evaluate.retarget_body(p, variant)
        np.testing.assert_allclose(unit(q), unit(p), atol=1e-9)
        want = np.array([factor(n) for n in CANONICAL_JOINTS]) * body.bone_lengths(p)
        lengths = np.linalg.norm(body.bone_vectors(q), axis=-1)      # every frame, rigid
        np.testing.assert_allclose(lengths[:, 1:], np.broadcast_to(want[1:], lengths[:, 1:].shape),
                                   rtol=1e-9)
        travel = lambda x: np.linalg.norm(np.diff(x[:, 0, [0, 2]], axis=0), axis=-1).sum()
        leg = body.leg_length(body.bone_lengths(q)) / body.leg_length(body.bone_lengths(p))
        assert travel(q) == pytest.approx(leg * travel(p), rel=1e-9)
        if height:
            assert h == pytest.approx(height, rel=1e-9)
        else:
            assert 1.05 < h < 1.2
    q, h = evaluate.retarget_body(p, "rig_low_spine_high_neck")   # to the bones' jitter:
    j = {n: i for i, n in enumerate(CANONICAL_JOINTS)}             # the body is made rigid
    slid = p[:, j["spine"]] - 0.15 * (p[:, j["chest"]] - p[:, j["hips"]])
    assert np.linalg.norm(q[:, j["spine"]] - slid, axis=-1).max() < 2.0
    assert np.linalg.norm(q[:, j["spine"]] - p[:, j["spine"]], axis=-1).min() > 20.0
    np.testing.assert_allclose(q[:, j["hips"]], p[:, j["hips"]], atol=1e-9)
    assert np.linalg.norm(q[:, [j["chest"], j["head"]]] - p[:, [j["chest"], j["head"]]],
                          axis=-1).max() < 5.0
    assert h == pytest.approx(1.0, abs=0.01)


@needs_mocap
def test_evaluate_bodies_reports_each_body_and_the_sensitivities(tmp_path):
    """``--bodies``: every variant scored on the same windows; a body 15 % taller moves
    15 % farther, so the trivial forecasts' errors grow by that (to the captured bones'
    frame-to-frame jitter, which the retargeted rigid body drops): sensitivity at least 15 %
    in mm, none per unit of motion; every model has all three sensitivities."""
    shutil.copy(os.path.join(MOCAP, "cmu_cc", "003_01.bvh"), tmp_path / "walk.bvh")
    evaluate = load_script("evaluate")
    rep = evaluate.main(["--data", str(tmp_path), "--format", "bvh", "--all-files",
                         "--threads", "1", "--models", "zero_velocity,constant_velocity,histrep",
                         "--bodies", "--report", str(tmp_path / "bodies.json")])
    bodies = rep["bodies"]
    assert set(bodies["variants"]) == set(evaluate.BODY_VARIANTS)
    assert all(v["windows"] == rep["windows"] for v in bodies["variants"].values())
    tall = bodies["variants"]["tall"]
    assert tall["height_factor"] == pytest.approx(1.15, abs=1e-3)
    for m in ("zero_velocity", "constant_velocity"):
        np.testing.assert_allclose(tall["mpjpe_mm"][m], 1.15 * np.array(rep["mpjpe_mm"][m]),
                                   rtol=1e-3, atol=0.1)
    for key in ("sensitivity_400ms", "sensitivity_400ms_per_height",
                "sensitivity_400ms_per_motion"):
        assert set(bodies[key]) == {"zero_velocity", "constant_velocity", "histrep"}, key
    assert bodies["sensitivity_400ms"]["zero_velocity"] >= 0.15 - 1e-6
    assert bodies["sensitivity_400ms_per_motion"]["zero_velocity"] == 0.0
    assert 0.0 < bodies["sensitivity_400ms_per_motion"]["histrep"] < 0.5
    assert json.loads((tmp_path / "bodies.json").read_text())["bodies"] == bodies


def test_evaluate_bad_input_is_one_line_and_exit_1(tmp_path):
    """Run as a batch script, a missing skeleton file is one error line, not a traceback."""
    import subprocess
    import sys
    script = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))),
                          "scripts", "evaluate.py")
    run = subprocess.run([sys.executable, script, "--format", "h36m", "--data", str(tmp_path),
                          "--skeleton", str(tmp_path / "missing.json"),
                          "--models", "zero_velocity"], capture_output=True, text=True)
    assert run.returncode == 1
    assert run.stderr.strip().splitlines() == [
        f"evaluate.py: error: h36m_skeleton.json not found (tried {tmp_path / 'missing.json'})"]
