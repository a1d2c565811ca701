"""CI smoke test of the training pipeline: a few steps on two clips, ONNX export, parity.

  python scripts/training/smoke_test.py [--data ../shared/data/mocap] [--skeleton JSON]

Trains tiny HistRep and DeFT-Net models for a few iterations on one training and one
validation clip, exports both to ONNX (train.py fails when the onnxruntime output differs
from PyTorch by 1e-3 mm or more), runs them through the add-on's Predictor and checks that
a DeFT-Net widened from the HistRep checkpoint (``--init``) reproduces HistRep, with the
full and with a smaller second-window branch, and that impossible branch sizes are refused
in one line. Then the
same with ``--format h36m`` on files it writes in the Human3.6M exp-map layout (S11 train,
S1 validation, S5 test, with an anchor CSV), and scripts/evaluate.py --format h36m on the
exported 22-joint models, which must report the paper's 32-joint metric. Last,
``torchrun --standalone --nproc_per_node 2`` (gloo, CPU) trains HistRep for a few steps and
must give the weights of one process on the same global batch and seed, with the checkpoint
and the ONNX written by rank 0 alone; a global batch not divisible by 2 is refused in one line.
Exits non-zero on any failure.
"""
import argparse
import importlib.util
import json
import os
import re
import shutil
import subprocess
import sys
import tempfile
import traceback

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import train  # noqa: E402
from datasets import ROOT  # noqa: E402

TRAIN = "bandai_namco/dataset-2_walk_normal_001.bvh"
VAL = "bandai_namco/dataset-2_walk_exhausted_001.bvh"


SHARED = os.path.join(os.path.dirname(ROOT), "shared", "data")
TINY = ["--epochs", "2", "--max-steps", "4", "--d-model", "32", "--num-stage", "1",
        "--threads", "2"]


def write_h36m(root, subjects, rows=1400, period=55):
    """Smooth periodic exp-map files (50 Hz) for ``subjects``, walking 1 and 2, and an
    anchor CSV in the authors' layout (an anchor every ``period`` raw frames)."""
    t = np.arange(rows) / 50.0
    lines = ["File,Period,mp4,mp4,Start Frame"]
    for i, subj in enumerate(subjects):
        os.makedirs(os.path.join(root, subj), exist_ok=True)
        for sub in (1, 2):
            rng = np.random.default_rng(10 * i + sub)
            x = np.zeros((rows, 99))
            x[:, :3] = rng.normal(scale=100.0, size=3)
            x[:, 3:] = 0.3 * np.sin(2 * np.pi * t[:, None] * 50.0 / period
                                    + rng.uniform(0, 6, 96))
            np.savetxt(os.path.join(root, subj, f"walking_{sub}.txt"), x, delimiter=",",
                       fmt="%.6f")
            frames = ",".join(str(k) for k in range(0, rows, period))
            lines.append(f"walking{sub}_s{subj[1:]}.txt,{period},a.mp4,b.mp4,{frames}")
    path = os.path.join(root, "anchors.csv")
    with open(path, "w", encoding="utf-8") as fh:
        fh.write("\n".join(lines) + "\n")
    return path


def h36m_checks(skeleton):
    """Train both models on written H3.6M files, evaluate them with the paper's metric."""
    from deftnet_addon.core.predict import Predictor, PredictError
    root = tempfile.mkdtemp(prefix="deftnet_smoke_h36m_")
    anchors = write_h36m(root, ["S11", "S1", "S5"])
    out = os.path.join(root, "models")
    for model in ("histrep", "deftnet"):
        s = train.main(["--model", model, "--format", "h36m", "--data", root, "--out", out,
                        "--anchors", anchors, "--skeleton", skeleton] + TINY)
        assert s["onnx_parity_max_abs_mm"] < 1e-3 and s["in_features"] % 66 == 0, s
        assert s["train_clips"] == 2 and s["val_clips"] == 2, s        # S11 / S1 (C.3)
    with open(os.path.join(out, "models.json"), encoding="utf-8") as fh:
        cfg = json.load(fh)
    assert cfg["skeleton"] == "h36m22" and len(cfg["joints"]) == 22, cfg["joints"]
    assert not any("pose_blend" in m for m in cfg["models"].values())   # the shipped one's
    assert cfg["split"]["test"] == ["S5"] and cfg["split"]["validation"] == ["S1"]
    pred = Predictor(out, threads=1)
    try:
        pred.predict(np.zeros((60, 22, 3)), 25.0, "histrep")
        raise AssertionError("the armature path accepted an H3.6M model")
    except PredictError as exc:
        assert "h36m22" in str(exc)
    spec = importlib.util.spec_from_file_location(
        "deftnet_evaluate", os.path.join(ROOT, "scripts", "evaluate.py"))
    evaluate = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(evaluate)
    report = evaluate.main(["--data", root, "--format", "h36m", "--model-dir", out,
                            "--anchors", anchors, "--skeleton", skeleton, "--both",
                            "--threads", "1"])
    for variant, rep in report.items():
        assert rep["skeleton"] == "h36m22" and "32-joint" in rep["metric"], rep["metric"]
        assert "32-joint metric" in rep["protocol"] and "NOT" not in rep["metric"]
        assert 200 <= rep["windows"] <= 256 and "mpjpe_root_relative_mm" not in rep
        for m, v in rep["mpjpe_mm"].items():
            assert len(v) == 25 and np.isfinite(v).all(), (variant, m)
        assert set(rep["mpjpe_mm_per_action"]) == {"walking"}
    return "--format h36m training, export and the 32-joint evaluation"


def check(label, fn):
    """Run one check: print ``ok: <what fn returns>`` or ``FAIL: label`` with the traceback."""
    try:
        said = fn()
    except Exception:                                              # noqa: BLE001
        traceback.print_exc()
        print(f"FAIL: {label}")
        return False
    print(f"ok: {said or label}")
    return True


def train_bvh(model, data, out):
    s = train.main(["--model", model, "--data", data, "--out", out,
                    "--train-files", TRAIN, "--val-files", VAL] + TINY)
    assert s["onnx_parity_max_abs_mm"] < 1e-3
    return f"{model} trained {s['epochs_run']} epoch(s), parity {s['onnx_parity_max_abs_mm']:.2e} mm"


def widened_start(data, out):
    """DeFT-Net started from the HistRep checkpoint reproduces HistRep, with the paper's
    second-window branch and with a smaller one, then trains (the smaller one)."""
    import torch
    from models import AttModel, dual_window_state, load_checkpoint
    state = load_checkpoint(os.path.join(out, "histrep.pt"))
    hp = dict(d_model=state["hp"]["d_model"], num_stage=state["hp"]["num_stage"],
              future_pad=state["hp"]["future_pad"])
    single = AttModel(state["d_in"], **hp)
    single.load_state_dict(state["state_dict"])
    single.eval()
    x = torch.randn(4, 50, 2 * state["d_in"]) * 300.0
    worst = 0.0
    for nodes in (None, 8):
        dual = AttModel(2 * state["d_in"], second_window_nodes=nodes, **hp)
        dual.load_state_dict(dual_window_state(state["state_dict"], dual))
        dual.eval()
        with torch.no_grad():
            y = dual(x)
            diff = float((y[..., :state["d_in"]] - single(x[..., :state["d_in"]])).abs().max())
        assert y.shape[-1] == state["d_in"] + (nodes or state["d_in"]), y.shape
        assert diff < 1e-3, (nodes, diff)
        worst = max(worst, diff)
    s = train.main(["--model", "deftnet", "--data", data, "--out", os.path.join(out, "widened"),
                    "--train-files", TRAIN, "--val-files", VAL,
                    "--init", os.path.join(out, "histrep.pt"), "--horizon-weights", "early",
                    "--second-window-nodes", "8"] + TINY)
    assert s["onnx_parity_max_abs_mm"] < 1e-3 and s["horizon_weights"] == "early", s
    assert s["second_window_nodes"] == 8, s
    return (f"DeFT-Net widened from HistRep matches it to {worst:.1e} mm (second window on "
            "57 and on 8 nodes) and trains (early horizon weights, 8 nodes)")


def second_window_refusals(data, out):
    """A second-window size the model cannot have, or one that differs from the checkpoint
    it continues, is refused in one line before anything is written."""
    cases = ((["--model", "histrep", "--second-window-nodes", "4"],
              "error: --second-window-nodes needs a dual-window model, not histrep"),
             (["--model", "deftnet", "--second-window-nodes", "0"],
              "second_window_nodes must be in 1..57 for a dual window of 114 channels, got 0"),
             (["--model", "deftnet", "--init", os.path.join(out, "deftnet.pt"),
               "--second-window-nodes", "8"],
              "has a second-window branch of 57 nodes, not 8: continue it without "
              "--second-window-nodes"),
             (["--model", "histrep", "--future-pad", "previous_cycle"],
              "error: --future-pad previous_cycle needs a dual-window model, not histrep"))
    for i, (args, said) in enumerate(cases):
        dest = os.path.join(out, f"refused_{i}")
        try:
            train.main(args + ["--data", data, "--out", dest, "--train-files", TRAIN,
                               "--val-files", VAL] + TINY)
        except (SystemExit, ValueError) as exc:
            assert said in str(exc) and "\n" not in str(exc), (args, str(exc))
        else:
            raise AssertionError(f"{args} trained")
        assert not os.path.isdir(dest) or not os.listdir(dest), os.listdir(dest)
    return (f"{len(cases)} impossible second-window sizes and pads refused in one line, "
            "nothing written")


def velocity_pad_base():
    """With a zero correction a velocity-padded model forecasts its base exactly (20 DCT
    coefficients of 20 frames: nothing is truncated): constant velocity, or the pose carried
    at the hips' velocity with each joint's own velocity damped from the first frame
    (``hips_velocity``) or from the second (``decaying_velocity``: frame 1 is constant
    velocity), and with the pose's velocity settling on the hips' mean velocity of the last
    25 frames (``mean_hips_velocity``)."""
    import torch
    from models import AttModel
    worst = 0.0
    for pad, channels in (("velocity", 57), ("hips_velocity", 57), ("hips_velocity", 114),
                          ("decaying_velocity", 57), ("decaying_velocity", 114),
                          ("mean_hips_velocity", 57), ("mean_hips_velocity", 114)):
        model = AttModel(channels, d_model=32, num_stage=1, future_pad=pad)
        with torch.no_grad():
            model.gcn.gc7.weight.zero_()
            model.gcn.gc7.bias.zero_()
        model.eval()
        x = torch.randn(3, 50, channels, dtype=torch.float32) * 300.0
        with torch.no_grad():
            y = model(x)[:, 10:]
        v = x[:, -1] - x[:, -2]
        k = torch.arange(1, 11, dtype=torch.float32).reshape(1, -1, 1)
        if pad == "velocity":
            base = x[:, -1:] + k * v[:, None]
        else:
            carried = (x[:, -1] - x[:, -26]) / 25.0 if pad == "mean_hips_velocity" else v
            hips = carried.reshape(3, -1, 19, 3)[:, :, :1].expand(3, channels // 57, 19, 3)
            hips = hips.reshape(3, channels)
            first = 1 if pad == "hips_velocity" else 0
            damped = torch.tensor([sum(0.5 ** j for j in range(first, first + i))
                                   for i in range(1, 11)])
            base = x[:, -1:] + k * hips[:, None] + damped.reshape(1, -1, 1) * (v - hips)[:, None]
        worst = max(worst, float((y - base).abs().max()))
    assert worst < 1e-2, worst
    cycle = previous_cycle_base()
    return (f"velocity pads: a zero correction is the pad's base to {worst:.1e} mm; "
            f"previous_cycle (with and without the hips, gated) to {cycle:.1e} mm")


def previous_cycle_base():
    """``previous_cycle``: with a zero correction frame k is the mean-hips-velocity base mixed
    (1 - 0.5^(k-1)) with the previous cycle's motion about the hips (W2's last 11 frames)
    turned by the heading change over the cycle; ``previous_cycle_hips`` mixes in the
    cycle's hips path too; a single-window model refuses both. ``gated_cycle`` is the
    mean-hips-velocity base on random (aperiodic) motion and ``previous_cycle_hips`` where
    the last 10 poses repeat the cycle before. The worst difference (mm)
    from that formula, written here with angles."""
    import torch
    from models import AttModel
    worst = 0.0
    x = torch.randn(3, 50, 114, dtype=torch.float32) * 300.0
    w = x.numpy().astype(np.float64).reshape(3, 50, 2, 19, 3)
    w1, prev = w[:, :, 0], w[:, 39:, 1]                          # prev: the cycle's 11 frames
    last, v = w1[:, -1], w1[:, -1] - w1[:, -2]
    mean = (w1[:, -1, 0] - w1[:, -26, 0]) / 25.0
    across = prev[:, 0, 11] - prev[:, 0, 15] + prev[:, 0, 5] - prev[:, 0, 8]
    yaw = np.arctan2(-across[:, 2], across[:, 0])               # the cycle's heading from +Z
    for pad in ("previous_cycle", "previous_cycle_hips"):
        model = AttModel(114, d_model=32, num_stage=1, future_pad=pad)
        with torch.no_grad():
            model.gcn.gc7.weight.zero_()
            model.gcn.gc7.bias.zero_()
        model.eval()
        with torch.no_grad():
            y = model(x)[:, 10:, :57].numpy().astype(np.float64).reshape(3, 10, 19, 3)
        hips_too = pad == "previous_cycle_hips"
        for k in range(1, 11):
            base = (last + k * mean[:, None]
                    + sum(0.5 ** j for j in range(k)) * (v - mean[:, None]))
            d = ((prev[:, k] - prev[:, 0]) if hips_too else
                 (prev[:, k] - prev[:, k, :1]) - (prev[:, 0] - prev[:, 0, :1]))
            turned = np.empty_like(d)
            for i, a in enumerate(-yaw):                          # about +Y by -yaw
                rot = np.array([[np.cos(a), 0.0, np.sin(a)], [0.0, 1.0, 0.0],
                                [-np.sin(a), 0.0, np.cos(a)]])
                turned[i] = d[i] @ rot.T
            replay = (last if hips_too else base[:, :1] + (last - last[:, :1])) + turned
            want = base + (1.0 - 0.5 ** (k - 1)) * (replay - base)
            worst = max(worst, float(np.abs(y[:, k - 1] - want).max()))
        try:
            AttModel(57, d_model=32, num_stage=1, future_pad=pad)
        except ValueError as exc:
            assert "dual-window" in str(exc), exc
        else:
            raise AssertionError(f"a single-window model took the {pad} pad")
    gated = AttModel(114, d_model=32, num_stage=1, future_pad="gated_cycle")
    periodic = x.clone()
    periodic[:, 30:40, 57:] = periodic[:, 40:50, :57]              # the last cycle repeated
    for pad, inputs in (("mean_hips_velocity", x), ("previous_cycle_hips", periodic)):
        other = AttModel(114, d_model=32, num_stage=1, future_pad=pad)
        for net in (gated, other):
            with torch.no_grad():
                net.gcn.gc7.weight.zero_()
                net.gcn.gc7.bias.zero_()
            net.eval()
        with torch.no_grad():
            diff = float((gated(inputs)[:, 10:, :57] - other(inputs)[:, 10:, :57]).abs().max())
        worst = max(worst, diff)
    assert worst < 1e-2, worst
    return worst


def clip_cache_key():
    """The clip cache is keyed by the source of the modules that make a clip, not the others."""
    import datasets
    made_by = set(datasets.clip_sources())
    assert {"mocap", "bvh", "retime", "contacts", "rig_mapping", "features"} <= made_by, made_by
    assert not made_by & {"predict", "pose_blend", "forecast", "windows", "config"}, made_by
    here = os.path.abspath(__file__)
    keys = {datasets._cache_path("c", here, False, 25.0, stamp) for stamp in ("a", "b")}
    assert len(keys) == 2 and datasets._code_stamp() == datasets._code_stamp()
    return f"keyed by {len(made_by)} clip-making modules: {', '.join(sorted(made_by))}"


def horizon_weighting():
    """``--horizon-weights early``: 1 on the reconstructed frames, 1/sqrt(frame) of mean 1 on
    the future ones; the weighted loss is the plain one scaled frame by frame. ``taper``: 1
    on a rollout's first pass, (10/frame)^2 beyond it. A masked frame leaves the sum only."""
    import torch
    uniform, early = (train.horizon_weights(k, 10, 10) for k in ("uniform", "early"))
    assert torch.equal(uniform, torch.ones(20))
    assert torch.equal(early[:10], torch.ones(10))
    assert abs(float(early[10:].mean()) - 1.0) < 1e-6
    assert bool((early[11:] < early[10:-1]).all())
    assert abs(float(early[10] / early[19]) - 10 ** 0.5) < 1e-5
    target = torch.zeros(2, 20, 19, 3)
    pred = torch.zeros(2, 20, 57)
    pred[:, 10, 0] = 3.0                                      # 3 mm on one joint of frame 1
    plain = float(train.loss_fn(pred, target, 19))
    assert abs(float(train.loss_fn(pred, target, 19, weights=uniform)) - plain) < 1e-9
    weighted = float(train.loss_fn(pred, target, 19, weights=early))
    assert abs(weighted - plain * float(early[10])) < 1e-6
    mask = torch.ones(2, 20)
    mask[0, 10] = 0.0                                         # window 0's frame 1 left out
    assert abs(float(train.loss_fn(pred, target, 19, mask=mask)) - plain / 2) < 1e-9
    taper = train.horizon_weights("taper", 10, 25, 10)           # a 25-frame rollout
    assert len(taper) == 35 and torch.equal(taper[:20], torch.ones(20))
    assert abs(float(taper[20]) - (10 / 11) ** 2) < 1e-6 and abs(float(taper[-1]) - 0.16) < 1e-6
    return (f"horizon weights: early frame 1 weighs {float(early[10]):.2f}, frame 10 "
            f"{float(early[19]):.2f}; taper frame 25 {float(taper[-1]):.2f}")


def rollout_training(data, out):
    """``--rollout-frames 25`` trains both models on the 25-frame forecast (DeFT-Net with the
    taper weights), and its later passes are the add-on's: the error of every frame and joint
    of the training rollout (its poses on the windows' bones, as the add-on shows them)
    equals that of :meth:`Predictor.rollout_yup` on the exported ONNX on the same windows."""
    import torch
    import datasets
    from models import AttModel, load_checkpoint
    from rollout import Rollout
    from deftnet_addon.core import mocap
    from deftnet_addon.core.body import body_norm, with_bone_lengths
    from deftnet_addon.core.config import load_config
    from deftnet_addon.core.features import model_frame_from_yup
    from deftnet_addon.core.predict import Predictor
    folder = os.path.join(out, "rollout")
    cfg = load_config()
    n, t, m = cfg["input_frames"], cfg["output_frames"], cfg["kernel_size"]
    bones = np.asarray(cfg["body"]["canonical_bone_mm"])
    clip = mocap.load_bvh_clip(os.path.join(data, VAL), 25.0)
    worst, said = 0.0, []
    for model in ("histrep", "deftnet"):
        weights = "taper" if model == "deftnet" else "uniform"
        s = train.main(["--model", model, "--data", data, "--out", folder, "--train-files",
                        TRAIN, "--val-files", VAL, "--rollout-frames", "25",
                        "--horizon-weights", weights] + TINY)
        assert s["rollout_frames"] == 25 and s["horizon_weights"] == weights, s
        assert s["onnx_parity_max_abs_mm"] < 1e-3, s
        state = load_checkpoint(os.path.join(folder, f"{model}.pt"))
        net = AttModel(state["d_in"], d_model=state["hp"]["d_model"],
                       num_stage=state["hp"]["num_stage"], future_pad=state["hp"]["future_pad"])
        net.load_state_dict(state["state_dict"])
        net.eval()
        x, y, ends, shift = datasets.clip_windows(clip, n, t, m, cfg["models"][model], stride=25,
                                                  extra_future=15, canonical_bones=bones)
        shifts = None if shift is None else np.full(len(ends), shift)
        with torch.no_grad():
            first = net(torch.from_numpy(x))[:, m:, :57]
            later, truth, whole = Rollout(25, n, t, m, 19, bones).later_passes(
                net, x, first, y, shifts)
        assert bool(whole.all())
        shown = [with_bone_lengths(p.numpy().reshape(len(p), -1, 19, 3), bones)   # as the
                 for p in (first, later)]                                         # add-on does
        e_train = np.concatenate((np.linalg.norm(shown[0] - y[:, m:m + t], axis=-1),
                                  np.linalg.norm(shown[1] - truth.numpy(), axis=-1)), 1)
        need = n + (shift or 0)
        hist = clip.positions[ends[:, None] - need + 1 + np.arange(need)[None, :]]
        hips = hist[:, -1:, :1]
        hist = body_norm(hist, bones).to_canonical(hist - hips) + hips   # the windows' body
        fut = Predictor(folder, models=[model]).rollout_yup(model, hist, 25, shifts, bones)
        e_add_on = np.linalg.norm(model_frame_from_yup(hist[:, -1]).yup_to_model(fut)
                                  - y[:, m:], axis=-1)
        worst = max(worst, float(np.abs(e_train - e_add_on).max()))
        said.append(f"{model} {len(ends)} windows")
    assert worst < 1e-2, worst
    return (f"rollout training: {', '.join(said)}: training and add-on rollouts agree to "
            f"{worst:.1e} mm on every frame 1-25")


def mirror_and_body_augmentation(data):
    """Mirroring a batch equals the windows of the mirrored clip; the augmented copies are
    other tempos and rigs of the same clip."""
    import dataclasses
    import torch
    import datasets
    from deftnet_addon.core import mocap
    from deftnet_addon.core.config import load_config
    from deftnet_addon.core.skeleton import LEFT_RIGHT_SWAP
    cfg = load_config()
    bones = cfg["body"]["canonical_bone_mm"]
    clip = mocap.load_bvh_clip(os.path.join(data, TRAIN), 25.0)
    flipped = dataclasses.replace(clip, positions=clip.positions[:, list(LEFT_RIGHT_SWAP)]
                                  * np.array([-1.0, 1.0, 1.0]))
    worst = 0.0
    for mcfg in (cfg["models"]["histrep"], cfg["models"]["deftnet"]):
        a = datasets.build_windows([clip], cfg, mcfg, canonical_bones=bones)
        b = datasets.build_windows([flipped], cfg, mcfg, canonical_bones=bones)
        x, y = datasets.Mirror(a["inputs"].shape[-1])(
            torch.from_numpy(a["inputs"]), torch.from_numpy(a["targets"]),
            torch.ones(len(a["inputs"]), dtype=torch.bool))
        worst = max(worst, float(np.abs(x.numpy() - b["inputs"]).max()),
                    float(np.abs(y.numpy() - b["targets"]).max()))
    assert worst < 1e-3, worst
    copies = datasets.augmented_clips([clip], 3, np.random.default_rng(0))
    speeds = [len(clip.positions) / len(c.positions) for c in copies]
    assert all(0.74 < v < 1.27 for v in speeds) and len(set(np.round(speeds, 3))) == 3, speeds
    spine = [float(np.abs(c.positions[0, 1] - clip.positions[0, 1]).max()) for c in copies]
    assert all(v > 0.01 for v in spine), spine               # the spine joint moved
    # turning: an arc of the same steps and bones; the heading gains the rate times the time
    from deftnet_addon.core import body
    from deftnet_addon.core.features import heading_rotation
    rate = np.radians(40.0) / 25.0
    turned = datasets.turning(clip.positions, rate)
    bones_kept = float(np.abs(body.bone_lengths(turned) - body.bone_lengths(clip.positions)).max())
    step = lambda p: np.linalg.norm(np.diff(p[:, 0], axis=0), axis=-1)
    steps_kept = float(np.abs(step(turned) - step(clip.positions)).max())
    def yaw(p):
        row = heading_rotation(p)[:, 0]                                   # R_y(-yaw)'s row 0
        return np.unwrap(np.arctan2(-row[:, 2], row[:, 0]))
    gained = (yaw(turned) - yaw(clip.positions)) - (yaw(turned) - yaw(clip.positions))[0]
    turn_err = float(np.degrees(np.abs(gained - rate * np.arange(len(turned))).max()))
    assert bones_kept < 1e-6 and steps_kept < 1e-6 and turn_err < 1e-6, (bones_kept, steps_kept,
                                                                          turn_err)
    copies = datasets.augmented_clips([clip], 2, np.random.default_rng(0), turn_rate=60.0)
    turns = [abs(float(np.degrees((yaw(c.positions) - yaw(c.positions)[0])[-1]))) for c in copies]
    assert all(t > 1.0 for t in turns), turns
    return (f"mirrored batches = windows of the mirrored clip ({worst:.1e} mm); augmented "
            f"speeds {', '.join(f'{v:.2f}' for v in speeds)}; turned copies "
            f"{', '.join(f'{t:.0f}' for t in turns)} deg, heading exact to {turn_err:.0e} deg")


def previous_cycle_training(data, out):
    """DeFT-Net on the previous_cycle base, widened from the HistRep checkpoint: its
    models.json has the offset that base needs (-10), the export matches PyTorch, and the
    add-on's predictor forecasts from 50 + cycle - 10 frames of history."""
    from deftnet_addon.core.bvh import read_bvh
    from deftnet_addon.core.features import canonical_positions
    from deftnet_addon.core.predict import Predictor
    folder = os.path.join(out, "previous_cycle")
    s = train.main(["--model", "deftnet", "--data", data, "--out", folder,
                    "--train-files", TRAIN, "--val-files", VAL, "--future-pad", "previous_cycle",
                    "--init", os.path.join(out, "histrep.pt")] + TINY)
    assert s["onnx_parity_max_abs_mm"] < 1e-3, s
    with open(os.path.join(folder, "models.json"), encoding="utf-8") as fh:
        entry = json.load(fh)["models"]["deftnet"]
    assert entry["future_pad"] == "previous_cycle" and entry["offset"] == -10, entry
    pred = Predictor(folder, threads=1, models=["deftnet"])
    pos = canonical_positions(read_bvh(os.path.join(data, VAL)))
    p = pred.predict(pos, 30.0, "deftnet", up_axis=1, unit_to_mm=10.0)
    assert p.positions.shape == (25, 19, 3) and np.isfinite(p.positions).all()
    assert p.info["shift"] == int(round(p.info["period"])) - 10, p.info
    need = pred.frames_needed("deftnet", p.info["period"])
    assert need == 50 + p.info["shift"], (need, p.info)
    return (f"previous_cycle DeFT-Net trains (offset -10, parity "
            f"{s['onnx_parity_max_abs_mm']:.1e} mm) and forecasts from {need} frames")


def predictor_runs(data, out):
    from deftnet_addon.core.bvh import read_bvh
    from deftnet_addon.core.features import canonical_positions
    from deftnet_addon.core.predict import Predictor
    pred = Predictor(out, threads=1)
    pos = canonical_positions(read_bvh(os.path.join(data, VAL)))
    for model in ("histrep", "deftnet"):
        p = pred.predict(pos, 30.0, model, up_axis=1, unit_to_mm=10.0)
        assert p.positions.shape == (25, 19, 3) and np.isfinite(p.positions).all()
    return "Predictor runs both exported models"


def untrusted_checkpoint_refused():
    """A checkpoint that would run code when unpickled is refused, and the code never runs."""
    import pickle
    import torch
    from models import load_checkpoint
    folder = tempfile.mkdtemp(prefix="deftnet_ckpt_")
    flag = os.path.join(folder, "ran")

    class Payload:
        def __reduce__(self):
            return (open, (flag, "w"))

    path = os.path.join(folder, "evil.pt")
    torch.save({"state_dict": {}, "hp": Payload()}, path, pickle_module=pickle)
    try:
        load_checkpoint(path)
    except ValueError as exc:
        assert "not a readable DeFT-Net checkpoint" in str(exc), exc
    else:
        raise AssertionError("an unsafe checkpoint was loaded")
    assert not os.path.exists(flag), "the checkpoint's code ran"
    return "an unsafe checkpoint is refused without running its code"


# DDP parity: one epoch over 21 of the clip's 168 windows (stride 8) in 4 steps of 6, 6, 6
# and 3 windows (the last shared 1 + 2 by the ranks), so the checkpoint holds the final
# weights and an uneven share of a last batch is exercised.
DDP = ["--model", "histrep", "--train-files", TRAIN, "--val-files", VAL, "--epochs", "1",
       "--stride", "8", "--batch", "6", "--d-model", "32", "--num-stage", "1",
       "--threads", "1"]
# Tolerance. Both runs are float32 from the same seeded start; they differ in reduction order
# (each rank sums its share's gradients, DDP all-reduces the two sums; batch-norm statistics
# from all-reduced float64 sums instead of the native kernel), ~1e-7 relative in a gradient.
# Adam divides each step by sqrt(v), so near-zero gradient components turn that into a
# larger fraction of a step: a parameter may differ by at most 5% of the largest distance
# training moved any parameter (4 steps of lr 5e-5: 2e-4), measured ~4e-6; with dropout not
# sharded the runs differ by ~3e-4. The GraphConv biases feeding a batch norm (gc1, gc2)
# are left out: the norm cancels them, their gradient is rounding noise in both runs and Adam
# steps on it; the running means that carry them get the same absolute bound as the
# parameters (measured ~5e-6), the large first-layer statistics a relative 1e-4 (~1e-6).
DDP_MOVED_FRACTION, DDP_BUFFER_RTOL = 0.05, 1e-4
RECORDER = """import os, runpy, sys, torch
def record(what, real, path_arg):
    def call(*a, **k):
        with open(os.path.join(os.environ["DEFTNET_SMOKE_CALLS"], "rank" + os.environ["RANK"]),
                  "a", encoding="utf-8") as fh:
            fh.write(what + " " + os.path.basename(str(a[path_arg])) + "\\n")
        return real(*a, **k)
    return call
torch.save = record("save", torch.save, 1)
torch.onnx.export = record("onnx", torch.onnx.export, 2)
sys.argv = [sys.argv[1]] + sys.argv[2:]
runpy.run_path(sys.argv[0], run_name="__main__")
"""


def torchrun(args, folder, nproc=2, timeout=300):
    """``python -m torch.distributed.run --standalone`` of train.py on CPU processes (gloo),
    torch.save and torch.onnx.export calls recorded per rank in ``folder``/calls/rankN."""
    calls = os.path.join(folder, "calls")
    os.makedirs(calls, exist_ok=True)
    recorder = os.path.join(folder, "record_calls.py")
    with open(recorder, "w", encoding="utf-8") as fh:
        fh.write(RECORDER)
    env = dict(os.environ, CUDA_VISIBLE_DEVICES="", OMP_NUM_THREADS="1",
               DEFTNET_SMOKE_CALLS=calls)
    cmd = [sys.executable, "-m", "torch.distributed.run", "--standalone",
           "--nproc_per_node", str(nproc), recorder, os.path.join(HERE, "train.py")] + args
    run = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=timeout)
    return run, calls


def ddp_parity(data):
    """torchrun (2 gloo ranks) and one process: the same weights for the same global batch."""
    import torch
    from models import load_checkpoint
    folder = tempfile.mkdtemp(prefix="deftnet_smoke_ddp_")
    one, two = os.path.join(folder, "single"), os.path.join(folder, "ddp")
    single = train.main(DDP + ["--data", data, "--out", one])
    run, calls = torchrun(DDP + ["--data", data, "--out", two], folder)
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    with open(os.path.join(two, "models.json"), encoding="utf-8") as fh:
        ddp = json.load(fh)["models"]["histrep"]["training"]
    assert ddp["processes"] == 2 and single["processes"] == 1, (ddp, single)
    assert ddp["epochs_run"] == single["epochs_run"] == 1
    a = load_checkpoint(os.path.join(one, "histrep.pt"))["state_dict"]
    b = load_checkpoint(os.path.join(two, "histrep.pt"))["state_dict"]
    assert a.keys() == b.keys()
    model = seeded_start(a)
    cancelled = {k for k in a if re.search(r"\.gc[12]\.bias$", k)}
    params = {k for k, _ in model.named_parameters()} - cancelled
    start = model.state_dict()
    moved = max(float((a[k] - start[k]).abs().max()) for k in params)
    worst = max(float((a[k] - b[k]).abs().max()) for k in params)
    assert worst <= DDP_MOVED_FRACTION * moved, (worst, moved)
    for k in a.keys() - params - cancelled:
        if a[k].is_floating_point():                              # running statistics
            assert torch.allclose(a[k], b[k], rtol=DDP_BUFFER_RTOL,
                                  atol=DDP_MOVED_FRACTION * moved), k
        else:
            assert torch.equal(a[k], b[k]), k                     # num_batches_tracked
    dv = abs(ddp["val_mpjpe_mm"] - single["val_mpjpe_mm"])
    assert dv < 1e-3, (ddp["val_mpjpe_mm"], single["val_mpjpe_mm"])
    done = {r: open(os.path.join(calls, r), encoding="utf-8").read().split("\n")[:-1]
            for r in os.listdir(calls)}
    assert done == {"rank0": ["save histrep.pt", "onnx histrep.onnx"]}, done
    assert sorted(f for f in os.listdir(two) if f.endswith(".pt")) == ["histrep.pt"]
    assert run.stdout.count("epoch 1:") == 1, run.stdout
    return (f"torchrun 2 gloo ranks = 1 process: weights max abs diff {worst:.1e} "
            f"(training moved them {moved:.1e}), val {ddp['val_mpjpe_mm']:.4f} vs "
            f"{single['val_mpjpe_mm']:.4f} mm; only rank 0 saved and exported")


def seeded_start(like):
    """The seeded initial model of the DDP configuration (how far training moved it)."""
    from models import AttModel
    train.seed_all(0)
    return AttModel(like["convQ.0.weight"].shape[1], d_model=32, num_stage=1)


def ddp_batch_refused(data):
    """A global batch the 2 ranks cannot share evenly is refused in one line."""
    folder = tempfile.mkdtemp(prefix="deftnet_smoke_ddp_odd_")
    args = [a if a != "6" else "5" for a in DDP]
    run, calls = torchrun(args + ["--data", data, "--out", os.path.join(folder, "out")], folder)
    said = [ln for ln in (run.stdout + run.stderr).splitlines() if "not divisible" in ln]
    assert run.returncode != 0 and not os.listdir(calls), run.returncode
    assert said == ["error: --batch 5 is the global batch and is not divisible by the 2 "
                    "processes"], run.stdout + run.stderr
    return "a global batch of 5 on 2 ranks is refused in one line"


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=os.path.join(SHARED, "mocap"))
    ap.add_argument("--skeleton", default=os.path.join(SHARED, "h36m_skeleton.json"))
    args = ap.parse_args()
    # every folder the checks (and the torchrun workers they start) make goes under one
    # scratch folder, removed at the end: a CI machine's disk is not filled run after run
    scratch = tempfile.mkdtemp(prefix="deftnet_smoke_")
    before = os.environ.get("TMPDIR")
    tempfile.tempdir = os.environ["TMPDIR"] = scratch
    try:
        return run_checks(args)
    finally:
        tempfile.tempdir = None
        if before is None:
            del os.environ["TMPDIR"]
        else:
            os.environ["TMPDIR"] = before
        shutil.rmtree(scratch, ignore_errors=True)


def run_checks(args):
    """Run every check that the data found allows; the exit status (0: all passed)."""
    results = [check("untrusted checkpoint", untrusted_checkpoint_refused),
               check("velocity pad", velocity_pad_base),
               check("horizon weights", horizon_weighting),
               check("clip cache key", clip_cache_key)]
    if os.path.isfile(args.skeleton):
        results.append(check("--format h36m training/evaluation",
                             lambda: h36m_checks(args.skeleton)))
    else:
        print(f"SKIP: h36m_skeleton.json not found at {args.skeleton} (pass --skeleton)")
    if not os.path.isdir(args.data):
        # the same rule as the Blender suite's real-mocap tests: no shared data, no run
        print(f"SKIP: shared mocap folder not found at {args.data} (pass --data DIR)")
    else:
        for rel in (TRAIN, VAL):
            if not os.path.isfile(os.path.join(args.data, rel)):
                print(f"FAIL: missing data file {os.path.join(args.data, rel)}")
                return 1
        out = tempfile.mkdtemp(prefix="models_")
        results.append(check("mirror and augmentation",
                             lambda: mirror_and_body_augmentation(args.data)))
        results += [check(f"{m} training/export", lambda m=m: train_bvh(m, args.data, out))
                    for m in ("histrep", "deftnet")]
        if all(results):
            results.append(check("predictor on exported models",
                                 lambda: predictor_runs(args.data, out)))
            results.append(check("DeFT-Net widened from a HistRep checkpoint",
                                 lambda: widened_start(args.data, out)))
            results.append(check("previous_cycle training",
                                 lambda: previous_cycle_training(args.data, out)))
            results.append(check("second-window size refusals",
                                 lambda: second_window_refusals(args.data, out)))
            results.append(check("rollout training",
                                 lambda: rollout_training(args.data, out)))
        results.append(check("torchrun DDP parity", lambda: ddp_parity(args.data)))
        results.append(check("torchrun global batch refusal",
                             lambda: ddp_batch_refused(args.data)))
    print(f"{sum(results)} passed, {len(results) - sum(results)} failed")
    return 0 if all(results) else 1


if __name__ == "__main__":
    sys.exit(main())
