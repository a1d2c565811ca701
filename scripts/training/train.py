"""Train HistRep or DeFT-Net on BVH mocap or Human3.6M, keep the best validation checkpoint,
export ONNX.

  python scripts/training/train.py --model histrep --data ../shared/data/mocap --out DIR
  python scripts/training/train.py --model deftnet --data ../shared/data/mocap --out DIR
  python scripts/training/train.py --model deftnet --format h36m --data H36M_ROOT --out DIR
        [--anchors CSV] [--actions walking,walkingtogether | --actions all]

``--format h36m`` trains on the paper's 22 joints of the exponential-map files
(S*/<action>_<subact>.txt, rows 0, 2, 4, ... at 25 fps), split by subject (method.md C.3 for
walking+walkingtogether, the default; A.6 otherwise), re-timed for DeFT-Net on the anchor
CSV or detected contacts; validation is the paper's 32-joint metric, and DIR/models.json
says "skeleton": "h36m22" so that evaluate.py --format h36m scores it the paper's way.

HistRep trains on the original motion, DeFT-Net on motion re-timed on detected contacts
(the paper's configurations (a) and (c)). Defaults are the reduced CPU schedule of the model
card; ``--paper`` restores method.md's configuration (d=256, 12 stages, 50 epochs, every
window). ``--init CKPT --start-epoch E`` continues a stopped run from its checkpoint
(fresh Adam state; the loaded weights' validation is the bar a new checkpoint must beat);
``--model deftnet --init HISTREP.pt`` starts DeFT-Net from a trained HistRep, widened to the
dual window so that it begins exactly as HistRep (``models.dual_window_state``; the shipped
DeFT-Net is trained this way). ``--variant both`` trains on original and re-timed motion.
``--rollout-frames 25`` trains on the forecast the add-on shows: the 10-frame graph rolled
out on its own poses as the add-on rolls it out (:mod:`rollout`), the loss and validation
over all 25 frames.
Writes DIR/<model>.pt, DIR/<model>.onnx, DIR/<model>_log.jsonl and DIR/models.json.

Under ``torchrun --nproc_per_node N`` it trains with DistributedDataParallel (NCCL on GPUs,
gloo on CPU; :mod:`parallel`): ``--batch`` stays the global batch (each rank trains on
its 1/N share of every step; refused when not divisible by N), every rank has the same seed,
batch norm and dropout see the global batch (``models.shard_layers``), so the weights match
a single process's for the same global batch and seed within float tolerance. Validation and
early stopping are decided on rank 0; rank 0 alone writes the outputs.
"""
import argparse
import copy
import functools
import json
import os
import random
import sys
import time

import numpy as np
import torch

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)

import datasets                                       # noqa: E402
import parallel                                       # noqa: E402
import rollout                                        # noqa: E402
from datasets import ROOT                             # noqa: E402
from export_onnx import export, parity                # noqa: E402
from models import (AttModel, count_parameters, dual_window_state, load_checkpoint,  # noqa: E402
                    shard_layers)

from deftnet_addon.core import h36m, h36m_layout      # noqa: E402
from deftnet_addon.core.anchors import read_anchors  # noqa: E402
from deftnet_addon.core.config import CANONICAL_SKELETON, load_config, skeleton_of  # noqa: E402

REDUCED = {"d_model": 64, "num_stage": 4, "epochs": 30, "stride": 1, "batch": 32}
PAPER = {"d_model": 256, "num_stage": 12, "epochs": 50, "stride": 1, "batch": 32}
GAMMA_END = {"histrep": 0.1, "deftnet": 0.2}          # lr_final / lr_0 (method.md B.10, C.6)
HORIZON_WEIGHTS = ("uniform", "early", "taper")        # loss weights of the future frames


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--model", choices=("histrep", "deftnet"), required=True)
    ap.add_argument("--data", required=True,
                    help="folder of BVH files (searched recursively) or the H3.6M root")
    ap.add_argument("--format", choices=("bvh", "h36m"), default="bvh")
    ap.add_argument("--anchors", help="h36m: the authors' anchor CSV (else contacts are detected)")
    ap.add_argument("--skeleton", help="h36m: h36m_skeleton.json (default: beside --data, or "
                                       "the shared data folder)")
    ap.add_argument("--actions", default=",".join(h36m.DEFT_ACTIONS),
                    help="h36m: comma list, or 'all' for the 15 actions")
    ap.add_argument("--out", required=True)
    ap.add_argument("--paper", action="store_true", help="method.md's full configuration")
    for k in REDUCED:
        ap.add_argument("--" + k.replace("_", "-"), type=int, default=None)
    ap.add_argument("--lr", type=float, default=5e-4)
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--threads", type=int, default=1)
    ap.add_argument("--max-steps", type=int, default=None, help="stop after this many steps")
    ap.add_argument("--time-limit", type=float, default=None, help="seconds of training")
    ap.add_argument("--train-files", nargs="*", default=None, help="relative paths (smoke test)")
    ap.add_argument("--val-files", nargs="*", default=None)
    ap.add_argument("--val-stride", type=int, default=5)
    ap.add_argument("--variant", choices=("original", "retimed", "both"), default=None,
                    help="training and validation motion (default: original for histrep, "
                         "retimed for deftnet; both = the two together)")
    ap.add_argument("--init", default=None,
                    help="checkpoint (.pt) whose weights to load before training (continue a "
                         "run); a HistRep checkpoint for deftnet is widened to the dual window")
    ap.add_argument("--start-epoch", type=int, default=1,
                    help="first epoch of the schedule to run (with --init: continue a stopped run)")
    ap.add_argument("--future-pad", choices=AttModel.FUTURE_PADS, default=None,
                    help="residual base of the future frames: the last pose repeated (the "
                         "paper), constant-velocity extrapolation, or the pose carried at the "
                         "hips' velocity with the limbs' own velocity damped from the first "
                         "frame (hips_velocity) or from the second (decaying_velocity), or "
                         "the latter settling on the hips' mean velocity of the last second "
                         "(mean_hips_velocity), or, for DeFT-Net, that base with the limbs "
                         "replaying the previous gait cycle (previous_cycle; with the hips path "
                         "too: previous_cycle_hips; that, gated by how periodic the motion is: "
                         "gated_cycle; the second window then ends 10 frames after one cycle "
                         "back); see models.AttModel "
                         "(default: the --init "
                         "checkpoint's, else velocity)")
    ap.add_argument("--body", choices=("canonical", "performer"), default="canonical",
                    help="bvh: move every window onto the canonical body of models.json "
                         "(body-invariant model) or keep the performer's own bones")
    ap.add_argument("--augment", type=int, default=1,
                    help="bvh: tempo-warped, re-rigged copies per training clip")
    ap.add_argument("--turn-rate", type=float, default=0.0,
                    help="bvh: degrees per second, the most the augmented copies turn (each "
                         "at a random constant rate up to it; 0: they keep their heading)")
    ap.add_argument("--mirror", action=argparse.BooleanOptionalAction, default=True,
                    help="mirror a random half of every batch left/right")
    ap.add_argument("--weight-decay", type=float, default=0.0, help="AdamW weight decay")
    ap.add_argument("--second-window-nodes", type=int, default=None,
                    help="deftnet: graph nodes of the second window (default: one per channel, "
                         "the paper; fewer: a smaller second-window branch, its channels "
                         "projected onto that many nodes)")
    ap.add_argument("--horizon-weights", choices=HORIZON_WEIGHTS, default="uniform",
                    help="loss weight of the future frames: uniform (the paper), early "
                         "(proportional to 1/sqrt(frame), mean 1: the first frames weigh more), "
                         "or taper (with --rollout-frames: 1 on the first pass, (10/frame)^2 "
                         "beyond it); validation stays the plain mean over the future frames")
    ap.add_argument("--rollout-frames", type=int, default=None,
                    help="future frames the loss and validation cover: the add-on's rolled-out "
                         "forecast (default: one pass, output_frames; 25: the ghosts' second)")
    ap.add_argument("--lr-end", type=float, default=None,
                    help="final lr / --lr of the schedule (default 0.1 for histrep, 0.2 for "
                         "deftnet; the same value for both gives a like-for-like ablation)")
    ap.add_argument("--split", default=None,
                    help="bvh: JSON file of a split ({part: [file-name patterns]}) in place "
                         "of models.json's (e.g. a leave-one-person-out fold); written to "
                         "DIR/models.json")
    ap.add_argument("--cache", default=None,
                    help="bvh: folder that keeps the read (and re-timed) clips between runs")
    args = ap.parse_args(argv)
    if not args.turn_rate >= 0 or not np.isfinite(args.turn_rate):
        ap.error(f"--turn-rate must be 0 or more degrees per second, got {args.turn_rate:g}")
    return args


def seed_all(seed):
    random.seed(seed)
    np.random.seed(seed)
    torch.manual_seed(seed)


def horizon_weights(kind, kernel_size, output_n, pass_frames=None):
    """Per-frame loss weights (M+T,): 1 on the M reconstructed frames; on the T future frames
    1 (``"uniform"``), proportional to 1/sqrt(frame), scaled to a mean of 1 (``"early"``:
    frame 1 weighs twice the mean, frame 10 about 0.6 of it), or 1 up to ``pass_frames`` (one
    graph pass) and (pass_frames / frame)^2 beyond it (``"taper"``: a rolled-out forecast's
    later frames, whose errors grow with the horizon, do not outweigh the first pass; frame
    25 of 10-frame passes weighs 0.16)."""
    if kind not in HORIZON_WEIGHTS:
        raise ValueError(f"horizon weights must be one of {HORIZON_WEIGHTS}, got {kind!r}")
    k = torch.arange(1, output_n + 1, dtype=torch.float32)
    future = torch.ones(output_n)
    if kind == "early":
        future = 1.0 / k.sqrt()
        future = future / future.mean()
    elif kind == "taper":
        future = torch.clamp(float(pass_frames or output_n) / k, max=1.0) ** 2
    return torch.cat((torch.ones(kernel_size), future))


def loss_fn(pred, target, joints, total=None, weights=None, mask=None):
    """Mean L2 (mm) over batch x (M+T) frames x joints, first 3*joints channels, each frame
    scaled by ``weights`` (M+T,) when given and each window's frame by ``mask`` (B, M+T)
    (0 leaves it out of the sum, not of the count); with ``total`` (the windows of the
    global batch, of which ``pred`` holds some) the sum over these windows divided by the
    global count, so that the ranks' shares add up to the mean."""
    b, l = pred.shape[:2]
    err = torch.linalg.norm(pred[..., :3 * joints].reshape(b, l, joints, 3) - target, dim=-1)
    if weights is not None:
        err = err * weights.to(err.device)[None, :, None]
    if mask is not None:
        err = err * mask.to(err.device)[:, :, None]
    return err.mean() if total is None else err.sum() / (total * l * joints)


def evaluate(model, data, cfg, joints, batch=256, device=torch.device("cpu"), roll=None):
    """Validation MPJPE (mm) over the T future frames and all joints, or with ``roll`` (a
    :class:`rollout.Rollout`) over its frames of the rolled-out forecast (the windows whose
    history is whole); for H3.6M models the paper's 32-joint metric (the 22 joint errors
    weighted by :func:`h36m_layout.weights32`)."""
    weights = h36m_layout.weights32() if skeleton_of(cfg) == h36m_layout.SKELETON else None
    model.eval()
    m, t = cfg["kernel_size"], cfg["output_frames"]
    errs = []
    with torch.no_grad():
        for i in range(0, len(data["inputs"]), batch):
            x = torch.from_numpy(data["inputs"][i:i + batch]).to(device)
            y = torch.from_numpy(data["targets"][i:i + batch][:, m:m + t]).to(device)
            p = model(x)[:, m:, :3 * joints]
            e = torch.linalg.norm(p.reshape(y.shape) - y, dim=-1)
            keep = slice(None)
            if roll is not None:
                later, truth, whole = roll.later_passes(
                    model, x.cpu().numpy(), p, data["targets"][i:i + batch],
                    batch_shifts(data, slice(i, i + batch)), device)
                e = torch.cat((e, torch.linalg.norm(later.reshape(truth.shape) - truth,
                                                    dim=-1)), dim=1)
                keep = whole.cpu().numpy()
            e = e.cpu().numpy()[keep]
            errs.append(e.mean(axis=(1, 2)) if weights is None else (e @ weights).mean(axis=1))
    model.train()
    return float(np.concatenate(errs).mean())


def batch_shifts(data, rows):
    """The DeFT shifts (B,) of ``data``'s windows ``rows``; None for HistRep's windows."""
    shifts = data["shift"][rows]
    return None if len(shifts) and shifts[0] < 0 else shifts


def main(argv=None):
    """Train, keep the best checkpoint, export ONNX; the summary (None on ranks other than 0)."""
    args = parse(argv)
    hp = dict(PAPER if args.paper else REDUCED)
    for k in REDUCED:
        if getattr(args, k) is not None:
            hp[k] = getattr(args, k)
    group = parallel.start()
    try:
        if hp["batch"] % group.world:
            group.barrier()                           # every rank got here: one line, from rank 0
            raise SystemExit(f"error: --batch {hp['batch']} is the global batch and is not "
                             f"divisible by the {group.world} processes" if group.lead else 1)
        return run_training(args, hp, group)
    finally:
        parallel.finish(group)


def cpu_state(model):
    """``model``'s state_dict on the CPU (a checkpoint that loads without a GPU)."""
    return {k: v.detach().cpu() for k, v in model.state_dict().items()}


def run_training(args, hp, group):
    """:func:`main` in the process group ``group`` (one process: ``parallel.Group()``)."""
    say = print if group.lead else (lambda *a, **k: None)
    torch.set_num_threads(args.threads)
    seed_all(args.seed)
    cfg = load_config()
    if args.format == "h36m":
        actions = h36m.ACTIONS if args.actions == "all" else args.actions.split(",")
        cfg = datasets.h36m_config(cfg, actions)
        sk = h36m.load_skeleton(h36m.find_skeleton(args.data, args.skeleton, os.path.join(
            os.path.dirname(ROOT), "shared", "data", "h36m_skeleton.json")))
        anchors = read_anchors(args.anchors) if args.anchors else None

        def load(data, split, part, retimed, files):
            return datasets.load_h36m_clips(data, split, part, retimed, files, sk, anchors,
                                            log=say)
    else:
        load = functools.partial(datasets.load_clips, log=say, cache=args.cache)
        if args.split:
            with open(args.split, encoding="utf-8") as fh:
                cfg["split"] = dict(cfg["split"], **json.load(fh))
    if (os.path.exists(os.path.join(args.out, "models.json"))
            and skeleton_of(load_config(args.out)) != skeleton_of(cfg)):
        raise SystemExit(f"{args.out} holds models of another skeleton than "
                         f"{skeleton_of(cfg)}: use another --out")
    frames = cfg["output_frames"] if args.rollout_frames is None else args.rollout_frames
    if frames < cfg["output_frames"]:
        raise SystemExit(f"error: --rollout-frames {frames} is shorter than one pass "
                         f"({cfg['output_frames']} frames)")
    if args.horizon_weights == "taper" and frames == cfg["output_frames"]:
        raise SystemExit("error: --horizon-weights taper weighs the frames after the first "
                         "pass: give --rollout-frames (e.g. 25)")
    os.makedirs(args.out, exist_ok=True)
    mcfg = dict(cfg["models"][args.model])
    mcfg.pop("pose_blend", None)        # fitted to one network (fit_pose_blend.py), not this one
    canonical = args.format == "bvh" and args.body == "canonical"
    bones = cfg["body"]["canonical_bone_mm"] if canonical else None
    mcfg["body_invariant"] = canonical
    variant = args.variant or ("retimed" if args.model == "deftnet" else "original")
    init = load_checkpoint(args.init) if args.init else None
    hp["future_pad"] = (args.future_pad or (init or {}).get("hp", {}).get("future_pad")
                        or "velocity")
    mcfg["future_pad"] = hp["future_pad"]
    if hp["future_pad"] in AttModel.REPLAY_PADS:     # W2's last T frames: the last cycle's
        if not mcfg.get("dual_window"):
            raise SystemExit(f"error: --future-pad {hp['future_pad']} needs a dual-window "
                             f"model, not {args.model}")
        mcfg["offset"] = -cfg["output_frames"]
    joints = len(cfg["joints"])
    t0 = time.time()

    def clips(part, files):
        return [clip for retimed in {"original": (False,), "retimed": (True,),
                                     "both": (False, True)}[variant]
                for clip in load(args.data, cfg["split"], part, retimed, files)]
    train_clips, val_clips = clips("train", args.train_files), clips("validation", args.val_files)
    for part, found in (("train", train_clips), ("validation", val_clips)):
        if not found:
            raise SystemExit(f"error: no usable {part} clips under {args.data} (--format "
                             f"{args.format}; that part of the split: {cfg['split'][part]})")
    if args.format == "bvh" and args.augment > 0:
        train_clips = train_clips + datasets.augmented_clips(
            train_clips, args.augment, np.random.default_rng(args.seed + 1), args.turn_rate)
    extra = frames - cfg["output_frames"]
    train = datasets.build_windows(train_clips, cfg, mcfg, stride=1, extra_future=extra,
                                   canonical_bones=bones)
    val = datasets.build_windows(val_clips, cfg, mcfg, stride=args.val_stride,
                                 extra_future=extra, canonical_bones=bones)
    roll = (rollout.Rollout(frames, cfg["input_frames"], cfg["output_frames"],
                            cfg["kernel_size"], joints, bones,
                            reframe=skeleton_of(cfg) == CANONICAL_SKELETON) if extra else None)
    say(f"{args.model}: {len(train_clips)} train clips, {len(train['inputs'])} windows; "
        f"{len(val_clips)} validation clips, {len(val['inputs'])} windows "
        f"({time.time() - t0:.1f} s)", flush=True)
    d_in = train["inputs"].shape[-1]
    init_nodes = (init or {}).get("hp", {}).get("second_window_nodes")
    hp["second_window_nodes"] = (init_nodes if args.second_window_nodes is None
                                 else args.second_window_nodes)
    if hp["second_window_nodes"] is not None and not mcfg.get("dual_window"):
        raise SystemExit(f"error: --second-window-nodes needs a dual-window model, "
                         f"not {args.model}")
    if init and init["d_in"] == d_in and hp["second_window_nodes"] != init_nodes:
        full = d_in // 2
        raise SystemExit(f"error: {args.init} has a second-window branch of "
                         f"{init_nodes or full} nodes, not {hp['second_window_nodes'] or full}: "
                         f"continue it without --second-window-nodes")
    model = AttModel(d_in, d_model=hp["d_model"], num_stage=hp["num_stage"],
                     kernel_size=cfg["kernel_size"], dct_n=cfg["dct_n"],
                     input_n=cfg["input_frames"], output_n=cfg["output_frames"],
                     future_pad=hp["future_pad"],
                     second_window_nodes=hp["second_window_nodes"])
    if init:
        if init["d_in"] == d_in:
            model.load_state_dict(init["state_dict"])
        elif 2 * init["d_in"] == d_in and mcfg.get("dual_window"):
            model.load_state_dict(dual_window_state(init["state_dict"], model))
            say(f"  init: single-window weights of {args.init} widened to the dual window",
                flush=True)
        else:
            raise SystemExit(f"{args.init}: {init['d_in']} input channels, this model has {d_in}")
    dev = group.device
    model.to(dev)
    net = model
    if group.launched:
        shard_layers(model, 0, 1)                     # global-batch batch norm from here on
        net = torch.nn.parallel.DistributedDataParallel(
            model, device_ids=[dev.index] if dev.type == "cuda" else None)
    opt = (torch.optim.AdamW(model.parameters(), lr=args.lr, weight_decay=args.weight_decay)
           if args.weight_decay else torch.optim.Adam(model.parameters(), lr=args.lr))
    gamma = (args.lr_end or GAMMA_END[args.model]) ** (1.0 / hp["epochs"])
    n_params = count_parameters(model)
    say(f"  d_model={hp['d_model']} stages={hp['num_stage']} params={n_params} "
        f"epochs={hp['epochs']} stride={hp['stride']} batch={hp['batch']} "
        f"pad={hp['future_pad']} body={'canonical' if canonical else 'performer'}"
        + (f" (global; {group.world} {dev.type} processes)" if group.launched else ""),
        flush=True)
    log_path = os.path.join(args.out, f"{args.model}_log.jsonl")
    log = open(log_path, "w", encoding="utf-8") if group.lead else None
    ckpt = os.path.join(args.out, f"{args.model}.pt")

    def validate():                                   # rank 0's figure decides on every rank
        return group.from_lead(evaluate(model, val, cfg, joints, device=dev, roll=roll)
                               if group.lead else 0.0)

    def save():
        if group.lead:
            torch.save({"state_dict": cpu_state(model), "hp": hp, "d_in": d_in}, ckpt)

    best, best_epoch, steps, t_train = float("inf"), -1, 0, time.time()
    if args.init:                                     # the loaded weights are the bar to beat
        best, best_epoch = validate(), args.start_epoch - 1
        save()
        if log:
            log.write(json.dumps({"epoch": best_epoch, "init": args.init,
                                  "val_mpjpe_mm": best}) + "\n")
        say(f"  init {args.init}: val {best:.2f} mm", flush=True)
    rng = np.random.default_rng(args.seed)
    xs, ys = torch.from_numpy(train["inputs"]), torch.from_numpy(train["targets"])
    mirror = datasets.Mirror(d_in) if args.mirror and args.format == "bvh" else None
    weights = horizon_weights(args.horizon_weights, cfg["kernel_size"], frames,
                              cfg["output_frames"])
    m, t = cfg["kernel_size"], cfg["output_frames"]
    stop = False
    epoch = args.start_epoch - 1
    for epoch in range(args.start_epoch, hp["epochs"] + 1):
        for param_group in opt.param_groups:         # decay before every epoch, 1 included
            param_group["lr"] = args.lr * gamma ** epoch
        sel = np.arange(int(rng.integers(hp["stride"])), len(xs), hp["stride"])
        sel = rng.permutation(sel)
        total, count = 0.0, 0
        for i in range(0, len(sel), hp["batch"]):
            batch = sel[i:i + hp["batch"]]
            if len(batch) < 2:                        # BatchNorm: skip a batch of one
                continue
            idx = torch.from_numpy(batch)
            flip = torch.from_numpy(rng.random(len(batch)) < 0.5) if mirror else None
            if group.launched:                        # this rank's share of the global batch
                rows = group.rows(len(batch))
                idx = idx[rows]
                flip = flip[rows] if mirror else None
                shard_layers(model, rows.start, len(batch))
            xb, yb = (xs[idx], ys[idx]) if mirror is None else mirror(xs[idx], ys[idx], flip)
            pred, yb, mask = net(xb.to(dev)), yb.to(dev), None
            if roll is not None:                      # the later passes on its own poses
                later, truth, whole = roll.later_passes(   # (model: one DDP forward a step)
                    model, xb.numpy(), pred[:, m:, :3 * joints], yb.cpu().numpy(),
                    batch_shifts(train, idx.numpy()), dev)
                pred = torch.cat((pred[:, :, :3 * joints], later), dim=1)
                yb = torch.cat((yb[:, :m + t], truth), dim=1)
                mask = torch.ones(pred.shape[:2], device=dev)
                mask[~whole, m + t:] = 0.0
            if group.launched:                        # DDP averages: the shares add to the mean
                loss = loss_fn(pred, yb, joints, len(batch), weights, mask) * group.world
            else:
                loss = loss_fn(pred, yb, joints, weights=weights, mask=mask)
            opt.zero_grad()
            loss.backward()
            torch.nn.utils.clip_grad_norm_(model.parameters(), 10000.0)
            opt.step()
            total += loss.item() * len(batch) / group.world
            count += len(batch)
            steps += 1
            late = bool(args.time_limit and time.time() - t_train > args.time_limit)
            if group.launched and args.time_limit:    # rank 0's clock, so all ranks stop together
                late = bool(group.from_lead(float(late)))
            if (args.max_steps and steps >= args.max_steps) or late:
                stop = True
                break
        total = group.all_sum(total)[0]
        v = validate()
        rec = {"epoch": epoch, "lr": opt.param_groups[0]["lr"], "train_loss": total / max(count, 1),
               "val_mpjpe_mm": v, "steps": steps, "seconds": round(time.time() - t_train, 1)}
        if log:
            log.write(json.dumps(rec) + "\n")
            log.flush()
        say(f"  epoch {epoch}: loss {rec['train_loss']:.2f} val {v:.2f} mm "
            f"({rec['seconds']} s)", flush=True)
        if v < best:
            best, best_epoch = v, epoch
            save()
        if stop:
            break
    train_s = time.time() - t_train
    summary = None
    if group.lead:                                    # the others wait on the barrier below
        log.close()
        onnx_path = os.path.join(args.out, mcfg["file"])
        diff = export_best(model.cpu(), ckpt, 3 * joints, onnx_path, val["inputs"])
        say(f"  best epoch {best_epoch} val {best:.2f} mm; exported {onnx_path}; "
            f"parity max abs diff {diff:.2e} mm", flush=True)
        summary = {"d_model": hp["d_model"], "num_stage": hp["num_stage"], "in_features": d_in,
                   "out_features": 3 * joints, "parameters": n_params, "epochs": hp["epochs"],
                   "epochs_run": epoch, "stride": hp["stride"], "batch": hp["batch"],
                   "lr": args.lr, "lr_gamma": gamma, "seed": args.seed, "paper_config": args.paper,
                   "training_motion": variant, "best_epoch": best_epoch,
                   "val_mpjpe_mm": best, "train_windows": int(len(train["inputs"])),
                   "val_windows": int(len(val["inputs"])), "train_clips": len(train_clips),
                   "val_clips": len(val_clips), "train_seconds": round(train_s, 1),
                   "threads": args.threads, "onnx_parity_max_abs_mm": diff,
                   "init": args.init, "start_epoch": args.start_epoch,
                   "augment_copies": args.augment if args.format == "bvh" else 0,
                   "turn_rate_deg_s": args.turn_rate if args.format == "bvh" else 0.0,
                   "mirror": bool(mirror), "weight_decay": args.weight_decay,
                   "second_window_nodes": hp["second_window_nodes"],
                   "horizon_weights": args.horizon_weights, "rollout_frames": frames,
                   "lr_end": args.lr_end or GAMMA_END[args.model], "split_file": args.split,
                   "data_format": args.format, "torch": torch.__version__,
                   "processes": group.world, "device": dev.type}
        out_cfg_path = os.path.join(args.out, "models.json")
        fresh = not os.path.exists(out_cfg_path)
        out_cfg = copy.deepcopy(cfg) if fresh else load_config(args.out)
        out_cfg.pop("_dir", None)
        if fresh:                       # the shipped networks' pose blends are theirs alone
            for entry in out_cfg["models"].values():
                entry.pop("pose_blend", None)
        out_cfg["models"][args.model] = dict(mcfg, training=summary)
        with open(out_cfg_path, "w", encoding="utf-8") as fh:
            json.dump(out_cfg, fh, indent=2)
    group.barrier()
    return summary


def export_best(model, ckpt, out_features, onnx_path, inputs):
    """Load the best checkpoint into ``model`` (CPU), export it to ONNX; the parity (mm)."""
    model.load_state_dict(load_checkpoint(ckpt)["state_dict"])
    model.eval()
    head = export(model, out_features, onnx_path, inputs)
    return parity(head, onnx_path, inputs[:512])


if __name__ == "__main__":
    try:
        main()
    except (OSError, ValueError) as exc:         # bad data, files or settings: one line
        sys.exit(parallel.error_line(exc))
    except Exception as exc:                     # noqa: BLE001  a failed rank: one line
        if not parallel.launched_by_torchrun():
            raise
        sys.exit(parallel.error_line(exc))
