"""Per-frame MPJPE of the predictors on held-out motion (numpy + onnxruntime only).

  python scripts/evaluate.py --data ../shared/data/mocap --format bvh [--retimed | --both]
        [--models zero_velocity,constant_velocity,histrep,deftnet] [--frames 25]
        [--report FILE.json] [--plot FILE.png] [--model-dir DIR]

``--format bvh`` evaluates the test part of the models' split (``models.json``) found under
DIR (every file when none matches, or with ``--all-files``): .bvh files are read directly,
.fbx/.glb/.gltf through Blender's own importers (run this script with the bpy wheel's
Python for those; their first animated armature's active action is scored); ``--format h36m`` reads the
exponential-map layout (S*/<action>_<subact>.txt) and uses the paper's test subject S5 and
256 seeded windows per action. Every model is scored on the *same* windows: those with
enough history for the most demanding requested model (DeFT's dual window). With models
trained on the paper's 22 H3.6M joints (``"skeleton": "h36m22"``, ``train.py --format
h36m``) the metric is the paper's: predictions placed into the 32-joint skeleton, mean over
the 32 joints (method.md D.1). With canonical-joint models (the shipped ones) errors are the
mean Euclidean distance (mm) over the 19 canonical joints (hips trajectory included), which
the tables and the report say. Frame k = 40*k ms after the last observed pose. ``--retimed``
evaluates motion re-timed on detected contacts (or on ``--anchors`` for h36m); ``--both``
writes ``{"original": report, "retimed": report}``. BVH joints come from ``--mapping
FILE.json`` (a rig mapping preset) when given, else from each file's skeleton structure.
A model with a ``pose_blend`` in ``models.json`` is scored with it (the forecast the add-on
shows); ``--no-pose-blend`` scores the networks alone (the report's ``pose_blend`` says which).

By person: the report's ``groups`` score each group of files of ``models.json``
``split.groups`` on its own (each known person, CMU subjects; the held-out styles of the
performers who are also in training), and ``generalisation_gap_400ms`` divides the error
at 400 ms of the held-out people's walking by that of the held-out styles' walking
(``generalisation_gap_400ms_root_relative``: the same for the root-relative error, which
leaves the hips trajectory out).
``--body NAME`` scores the clips retargeted to another body (:data:`BODY_VARIANTS`:
proportions, and rigs that place the spine, neck and hips joints elsewhere); ``--bodies`` scores every one and reports each model's
sensitivity at 400 ms (the largest relative change from the captured body: in mm, per
unit of body height, and per unit of motion, i.e. over zero velocity's change, which is how
much farther that body's joints move).
"""
import argparse
import dataclasses
import fnmatch
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _cli  # noqa: E402
import _cluster  # noqa: E402  (imports no Ray until --ray is used)
import _repo  # noqa: E402

from deftnet_addon.core import (body, h36m, h36m_clips, h36m_layout, mocap,  # noqa: E402
                                output_files)
from deftnet_addon.core.anchors import read_anchors               # noqa: E402
from deftnet_addon.core.config import (CycleTooShortError, history_shift, load_config,  # noqa: E402
                                       skeleton_of)
from deftnet_addon.core.metrics import mpjpe32_per_window, mpjpe_per_window  # noqa: E402
from deftnet_addon.core.rig_presets import fit_preset, load_preset  # noqa: E402
from deftnet_addon.core.skeleton import CANONICAL_JOINTS            # noqa: E402

ALL_MODELS = ("zero_velocity", "constant_velocity", "histrep", "deftnet")
MOTION_FILES = (".bvh", ".fbx", ".glb", ".gltf")      # --format bvh: FBX/glTF through Blender
TABLE_FRAMES = (1, 3, 5, 8, 9, 10, 15, 20, 25)       # the paper's Table 1 frames first
SHARED_SKELETON = os.path.join(_repo.ROOT, "..", "shared", "data", "h36m_skeleton.json")
METRIC_19 = "mean Euclidean error over the 19 canonical joints (mm), hips trajectory included"
NOT_PAPER = ("NOT the paper's 32-joint metric: these are 19-canonical-joint models, not "
             "Human3.6M 22-joint models (train them with train.py --format h36m)")
METRIC_32 = ("the paper's 32-joint MPJPE (mm, method.md D.1): the 22 predicted joints placed "
             "into the ground-truth 32-joint skeleton (fixed joints from ground truth, "
             "duplicates copied from their predicted partners), mean over all 32 joints of "
             "root-zeroed poses")


BODY_VARIANTS = {
    # name: ({joint: bone-length factor}, {joint: (slide, toward, from)}): the joint slides
    # by ``slide`` x (toward - from), the rig-placement variants (lengths follow from it)
    "short": ({"*": 0.85}, {}),
    "tall": ({"*": 1.15}, {}),
    "long_legged": ({"knee_l": 1.2, "ankle_l": 1.2, "knee_r": 1.2, "ankle_r": 1.2}, {}),
    "long_torso": ({"spine": 1.25, "chest": 1.25, "neck": 1.25}, {}),
    "rig_low_spine_high_neck": ({}, {"spine": (-0.15, "chest", "hips"),
                                     "neck": (0.15, "head", "chest")}),
    "rig_high_hips_low_neck": ({}, {"hips": (0.12, "spine", "hips"),
                                    "neck": (-0.12, "head", "chest")}),
}
_J = {name: i for i, name in enumerate(CANONICAL_JOINTS)}


def retarget_body(positions, variant):
    """Canonical positions (F, J, 3) of the same motion on body ``variant``: bone
    directions kept, lengths scaled (the hips trajectory by the legs' factor, about the
    first frame's hips on the floor), or joints slid along their chains as another rig
    places them; ``(positions, height factor)``."""
    lengths_f, slides = BODY_VARIANTS[variant]
    p = np.asarray(positions, np.float64).copy()
    for joint, (slide, toward, start) in slides.items():
        p[:, _J[joint]] += slide * (p[:, _J[toward]] - p[:, _J[start]])
    old = body.bone_lengths(p)
    factor = np.array([lengths_f.get(n, lengths_f.get("*", 1.0)) for n in CANONICAL_JOINTS])
    new = old * factor
    floor = p[0, 0].copy()
    floor[1] = p[0, :, 1].min()
    out = body.with_bone_lengths(p, new, body.leg_length(new) / body.leg_length(old), floor)
    return out, float(_height(new) / _height(body.bone_lengths(positions)))


def _height(lengths):
    """Ankle-to-head height of bone lengths (J,) standing straight."""
    return body.leg_length(lengths) + lengths[[_J[n] for n in ("spine", "chest", "neck",
                                                                "head")]].sum()


def parse(argv=None):
    ap = _cli.Parser(prog="evaluate.py", description=__doc__,
                     formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--format", choices=("bvh", "h36m"), default="bvh")
    ap.add_argument("--retimed", action="store_true")
    ap.add_argument("--both", action="store_true", help="original and re-timed in one report")
    ap.add_argument("--models", default=",".join(ALL_MODELS))
    ap.add_argument("--frames", type=_cli.positive_int, default=25)
    ap.add_argument("--report")
    ap.add_argument("--plot")
    ap.add_argument("--model-dir", default=None)
    ap.add_argument("--stride", type=_cli.positive_int, default=1,
                    help="bvh: frames between window ends")
    ap.add_argument("--all-files", action="store_true", help="bvh: ignore the split")
    ap.add_argument("--part", default="test", choices=("test", "validation", "train"),
                    help="bvh: which part of the split to evaluate (default test)")
    ap.add_argument("--anchors", help="h36m: authors' anchor CSV (else contacts are detected)")
    ap.add_argument("--skeleton", default=None, help="h36m skeleton JSON")
    ap.add_argument("--actions", default=None,
                    help="h36m: comma list (default: the actions an h36m22 model was trained "
                         "on, all 15 for canonical-joint models)")
    ap.add_argument("--subject", default="S5")
    ap.add_argument("--threads", type=_cli.positive_int, default=2)
    ap.add_argument("--no-pose-blend", action="store_true",
                    help="score the networks alone (a model's pose_blend of models.json unused)")
    ap.add_argument("--mapping", default=None, help="bvh: rig mapping preset (JSON)")
    ap.add_argument("--body", default=None, choices=sorted(BODY_VARIANTS),
                    help="bvh: score the clips retargeted to this body")
    ap.add_argument("--bodies", action="store_true",
                    help="bvh: score the captured body and every --body variant")
    _cluster.add_options(ap)
    args = ap.parse_args(argv)
    _cluster.check_options(ap, args)
    if args.ray is not None and args.format != "bvh":
        ap.error("--ray shards the clips of --format bvh; h36m runs in one process")
    if (args.body or args.bodies) and args.format != "bvh":
        ap.error("--body/--bodies retarget canonical-joint clips: use --format bvh")
    args.models = [m.strip() for m in args.models.split(",") if m.strip()]
    bad = [m for m in args.models if m not in ALL_MODELS]
    if not args.models:
        ap.error("--models names no model; choose from " + ", ".join(ALL_MODELS))
    if bad:
        ap.error("unknown model(s) " + ", ".join(bad) + "; choose from " + ", ".join(ALL_MODELS))
    return args


# ---------------------------------------------------------------- clips
def blender_clip(path, cfg, retimed, mapping=None):
    """A Clip of an FBX or glTF file, read through Blender's own importer (the bpy wheel);
    joints from ``mapping`` over the rig's mapping table, else from its structure."""
    try:
        import _bpy_env
        bpy = _bpy_env.start_bpy()
    except ImportError:
        raise ValueError("reading .fbx/.glb/.gltf needs Blender's bpy module "
                         "(run evaluate.py with the bpy wheel's Python)") from None
    from deftnet_addon.blender import anim_io, exchange, pipeline
    exchange.open_input(path)
    obj = exchange.animated_armatures()[0]
    motion, _ = anim_io.read_motion(obj)
    preset = fit_preset(mapping, obj.data.bones.keys()) if mapping else None
    return mocap.clip_from_motion(
        motion, os.path.basename(path), pipeline.rig_mapping(obj, preset), cfg["fps"], retimed,
        1000.0 * bpy.context.scene.unit_settings.scale_length, np.array(obj.matrix_world), 2)


_LOADED = {}


def load_clip(path, cfg, retimed, mapping=None):
    """A Clip of a BVH (read directly) or of an FBX/glTF (through Blender), a fresh copy of
    the one this process read before (``--bodies`` scores every clip seven times)."""
    key = (os.path.abspath(path), retimed, json.dumps(mapping, sort_keys=True))
    if key not in _LOADED:
        try:
            if path.lower().endswith(".bvh"):
                _LOADED[key] = mocap.load_bvh_clip(path, cfg["fps"], retimed, mapping=mapping)
            else:
                _LOADED[key] = blender_clip(path, cfg, retimed, mapping)
        except ValueError as exc:
            _LOADED[key] = exc
    if isinstance(_LOADED[key], ValueError):
        raise _LOADED[key]
    return dataclasses.replace(_LOADED[key])


def bvh_files(args, cfg):
    """``(files, which)``: the motion files under ``--data`` to score (relative paths) and
    which part they are."""
    files = mocap.list_bvh(args.data, MOTION_FILES)
    if not files:
        raise SystemExit(f"no {', '.join(MOTION_FILES)} files under {args.data}")
    test = [f for f in files if mocap.split_of(f, cfg.get("split", {})) == args.part]
    chosen = files if (args.all_files or not test) else test
    return chosen, (f"{args.part} split" if chosen is test else "all files")


def worker_state(setup):
    """``(args, cfg, predictor)`` of one process (a Ray worker's is built once, :mod:`_cluster`)."""
    args = setup
    return args, load_config(args.model_dir), predictor_for(args)


def run_task(state, task):
    """One clip's windows: ``task`` is ``(relative path, retimed)``; returns
    :func:`clip_windows`'s result (the serial loop and the Ray tasks both use this)."""
    args, cfg, predictor = state
    return clip_windows(args, cfg, predictor, *task)


def clip_windows(args, cfg, predictor, rel, retimed):
    """``("skipped", why)``, ``("none", None)`` (no window for the models) or ``("ok", (info,
    errors, root-relative errors))``: the per-window errors of one clip."""
    try:
        c = load_clip(os.path.join(args.data, rel), cfg, retimed, args.mapping_joints)
    except ValueError as exc:
        return "skipped", str(exc)
    c.name = rel
    height = None
    if args.body:
        c.positions, height = retarget_body(c.positions, args.body)
    need, shift = shifts_for(args.models, cfg, c.period)
    if need is None:
        return "none", None
    ends = mocap.window_ends(len(c.positions), need, args.frames, args.stride)
    errs, rel_errs, _groups = evaluate_windows([(c, ends, shift, None)], args.models, predictor,
                                               cfg, args.frames)
    info = {"clip": c.name, "frames": int(len(c.positions)), "period": round(c.period, 2),
            "windows": int(len(ends))}
    if height is not None:
        info["height_factor"] = round(height, 4)
    return "ok", (info, errs, rel_errs)


def bvh_windows(args, cfg, predictor, retimed):
    """Every clip's windows, clip by clip here or as Ray tasks (``--ray``): the clips' info
    and the per-model errors concatenated in file order (the same figures either way)."""
    files, chosen = bvh_files(args, cfg)
    tasks = [(rel, retimed) for rel in files]
    if args.ray is None:
        results = [clip_windows(args, cfg, predictor, *task) for task in tasks]
    else:
        import _cluster
        results = [r for r, _host, _seconds in _cluster.run(args, "evaluate", args, tasks,
                                                            lambda n, r: None)]
    info, errs, rel_errs = [], {m: [] for m in args.models}, {m: [] for m in args.models}
    for rel, result in zip(files, results):
        if isinstance(result, str):                       # a task the cluster lost
            result = ("skipped", result)
        status, value = result
        if status == "skipped":
            print(f"  skipped {rel}: {value}", file=sys.stderr)
        elif status == "ok":
            info.append(value[0])
            for m in args.models:
                errs[m].append(value[1][m])
                rel_errs[m].append(value[2][m])
    cat = lambda d: {m: np.concatenate(v) if v else np.zeros((0, args.frames))
                     for m, v in d.items()}
    return info, cat(errs), cat(rel_errs), chosen


def h36m_test_clips(args, cfg, retimed):
    """{(action, subact): Clip} of the test subject, in the joints of the models."""
    sk = h36m.load_skeleton(h36m.find_skeleton(args.data, args.skeleton, SHARED_SKELETON))
    joints = skeleton_of(cfg)
    if args.actions:
        actions = args.actions.split(",")
    elif joints == h36m_layout.SKELETON:
        actions = cfg["split"].get("actions", h36m.ACTIONS)
    else:
        actions = h36m.ACTIONS
    anchors = read_anchors(args.anchors) if args.anchors else {}
    clips = h36m_clips.load_clips(args.data, sk, [args.subject], actions, anchors, retimed,
                                  joints, log=lambda msg: print(msg, file=sys.stderr))
    return {(action, sub): c for (_, action, sub), c in clips.items()}


# ---------------------------------------------------------------- evaluation
WINDOW_OFFSET = 5
"""With DeFT-Net among the models every window holds input_frames + one gait cycle + this
many frames of history (the paper's dual window, offset 5), or more when the model needs
more: every release is scored on the same windows, whatever its own offset."""


def shifts_for(models, cfg, period):
    """(history frames of a clip's windows, DeFT-Net's shift); (None, None) when DeFT-Net
    cannot forecast the clip (no gait period, or a cycle too short for its offset)."""
    need = cfg["input_frames"]
    shift = None
    if "deftnet" in models:
        if not np.isfinite(period):
            return None, None
        try:
            shift = history_shift(cfg["models"]["deftnet"], period)
        except CycleTooShortError:
            return None, None
        need += max(shift, int(round(period)) + WINDOW_OFFSET)
    return need, shift


def predict_all(models, predictor, hist, shift, frames, n_input):
    out = {}
    last = hist[:, -1:]
    steps = np.arange(1, frames + 1)[None, :, None, None]
    if "zero_velocity" in models:
        out["zero_velocity"] = np.repeat(last, frames, axis=1)
    if "constant_velocity" in models:
        out["constant_velocity"] = last + steps * (hist[:, -1:] - hist[:, -2:-1])
    for name in ("histrep", "deftnet"):
        if name in models:
            # each model gets the history the add-on would give it (DeFT-Net: 50 + shift)
            h = hist[:, -n_input:] if name == "histrep" else hist[:, -(n_input + int(np.max(shift))):]
            parts = [predictor.rollout_yup(name, h[i:i + 512], frames,
                                           shift[i:i + 512] if name == "deftnet" else None)
                     for i in range(0, len(h), 512)]
            out[name] = np.concatenate(parts)
    return out


def evaluate_windows(items, models, predictor, cfg, frames, paper32=False):
    """items: list of (clip, ends, shift, group). Returns per-model (W, frames) errors, the
    root-relative ones (each pose minus its own hips; none with ``paper32``, whose poses are
    root-zeroed) and each window's group. ``paper32``: 22-joint predictions scored with the
    paper's 32-joint metric against ``clip.full``."""
    errs = {m: [] for m in models}
    rel = {m: [] for m in models}
    groups = []
    n = cfg["input_frames"]
    for clip, ends, shift, group in items:
        if len(ends) == 0:
            continue
        need = n + (shift or 0)
        hist = clip.positions[ends[:, None] - need + 1 + np.arange(need)[None, :]]
        fut = ends[:, None] + 1 + np.arange(frames)[None, :]
        gt = clip.positions[fut]
        sh = None if shift is None else np.full(len(ends), shift)
        preds = predict_all(models, predictor, hist, sh, frames, n)
        groups += [group] * len(ends)
        for m, p in preds.items():
            if paper32:
                errs[m].append(mpjpe32_per_window(p, clip.full[fut]))
                continue
            errs[m].append(mpjpe_per_window(p, gt))
            rel[m].append(mpjpe_per_window(p - p[:, :, :1], gt - gt[:, :, :1]))

    def cat(d):
        return {m: np.concatenate(v) if v else np.zeros((0, frames)) for m, v in d.items()}
    return cat(errs), (None if paper32 else cat(rel)), np.array(groups, dtype=object)


def _curves(errs, sel=slice(None)):
    return {m: [round(float(v), 3) for v in e[sel].mean(axis=0)] if len(e[sel]) else []
            for m, e in errs.items()}


def group_curves(cfg, clips_info, errs, rel):
    """The curves of each group of ``split.groups`` in ``models.json`` (each known person;
    the training performers' held-out styles; the motion the generalisation gap compares)
    and that gap per model: error at 400 ms of the group ``split.gap.people`` over that of
    ``split.gap.styles``, in the world and root-relative (``(groups, gap, gap_root_relative)``;
    the gaps are empty when a group has no window or the frames stop before 400 ms)."""
    split = cfg.get("split", {})
    names = [os.path.basename(c["clip"]) for c in clips_info for _ in range(c["windows"])]
    out = {}
    for g, pats in split.get("groups", {}).items():
        if g == "about":
            continue
        sel = np.array([any(fnmatch.fnmatch(n, p) for p in pats) for n in names], dtype=bool)
        if sel.any():
            out[g] = {"windows": int(sel.sum()), "mpjpe_mm": _curves(errs, sel),
                      "mpjpe_root_relative_mm": _curves(rel, sel)}
    gap_of = split.get("gap", {})
    people, styles = out.get(gap_of.get("people")), out.get(gap_of.get("styles"))
    def gap(key):
        if not (people and styles and len(next(iter(errs.values()))[0]) >= 10):
            return {}
        return {m: round(v[9] / styles[key][m][9], 3)
                for m, v in people[key].items() if v and styles[key][m]}
    return out, gap("mpjpe_mm"), gap("mpjpe_root_relative_mm")


def run(args, cfg, predictor, retimed):
    frames = args.frames
    items, clips_info = [], []
    paper32 = skeleton_of(cfg) == h36m_layout.SKELETON
    if args.format == "bvh":
        if paper32:
            raise SystemExit(f"the models in {cfg['_dir']} are for the Human3.6M 22 joints: "
                             "use --format h36m")
        clips_info, errs, rel, chosen = bvh_windows(args, cfg, predictor, retimed)
        protocol = (f"bvh {chosen}, window stride {args.stride}, joints "
                    + (f"from {os.path.basename(args.mapping)}" if args.mapping
                       else "found from each skeleton"))
    else:
        by_key = h36m_test_clips(args, cfg, retimed)
        actions = sorted({a for a, _ in by_key})
        skipped = 0
        for action in actions:
            c1, c2 = by_key.get((action, 1)), by_key.get((action, 2))
            if c1 is None or c2 is None:
                continue
            need = max(x for x in (shifts_for(args.models, cfg, c1.period)[0],
                                   shifts_for(args.models, cfg, c2.period)[0],
                                   cfg["input_frames"]) if x is not None)
            s1, s2 = h36m.test_indices_256(len(c1.positions), len(c2.positions), need)
            for c, starts in ((c1, s1), (c2, s2)):
                _, shift = shifts_for(args.models, cfg, c.period)
                ends = starts + need - 1
                ok = (starts >= 0) & (ends + frames < len(c.positions))
                skipped += int((~ok).sum())
                items.append((c, ends[ok], shift, action))
                clips_info.append({"clip": c.name, "frames": int(len(c.positions)),
                                   "period": round(c.period, 2), "windows": int(ok.sum())})
        dropped = f"{skipped} dropped: start < 0 with DeFT's longer history"
        protocol = (f"h36m {args.subject}, the paper's protocol: 256 seeded windows per action, "
                    f"32-joint metric ({dropped})" if paper32 else
                    f"h36m {args.subject}, 256 seeded windows per action ({dropped}), scored on "
                    f"19 canonical joints: {NOT_PAPER}")
        errs, rel, groups = evaluate_windows(items, args.models, predictor, cfg, frames,
                                             paper32)
    w = len(next(iter(errs.values())))
    report = {"fps": cfg["fps"], "windows": int(w), "frames": list(range(1, frames + 1)),
              "mpjpe_mm": _curves(errs), "retimed": retimed, "protocol": protocol,
              "pose_blend": not args.no_pose_blend,
              "skeleton": skeleton_of(cfg),
              "metric": METRIC_32 if paper32 else METRIC_19 + (
                  "; " + NOT_PAPER if args.format == "h36m" else ""),
              "clips": clips_info}
    if rel is not None:
        report["mpjpe_root_relative_mm"] = _curves(rel)
    if args.format == "bvh" and w:
        (report["groups"], report["generalisation_gap_400ms"],
         report["generalisation_gap_400ms_root_relative"]) = group_curves(cfg, clips_info, errs,
                                                                           rel)
    if args.body:
        report["body"] = args.body
    if args.format == "h36m":
        report["mpjpe_mm_per_action"] = {a: _curves(errs, groups == a)
                                         for a in sorted(set(groups))}
    return report


# ---------------------------------------------------------------- output
def table(report, title, key="mpjpe_mm"):
    frames = [k for k in TABLE_FRAMES if k <= len(report["frames"])]
    head = "| model | " + " | ".join(f"{k} ({40 * k} ms)" for k in frames) + " |"
    lines = [f"**{title}** ({report['windows']} windows)", "", head,
             "|" + "---|" * (len(frames) + 1)]
    for m, v in report[key].items():
        if v:
            lines.append(f"| {m} | " + " | ".join(f"{v[k - 1]:.1f}" for k in frames) + " |")
    return "\n".join(lines)


def plot(reports, path):
    """The per-frame curves as a PNG at ``path``: drawn to a temporary beside it, checked,
    then renamed (a failed write leaves no broken picture under the final name)."""
    output_files.remove_stale(path)
    temporary = output_files.temporary_path(path)
    try:
        _draw(reports, temporary)
        output_files.check_png(temporary)
    except OSError as exc:                      # a full disk, a folder we cannot write
        output_files.discard(temporary)
        raise output_files.OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    output_files.commit(temporary, path)


def _draw(reports, path):
    try:
        import matplotlib
        matplotlib.use("Agg")
        import matplotlib.pyplot as plt
    except ImportError:
        return _plot_numpy(reports, path)
    fig, axes = plt.subplots(1, len(reports), figsize=(6 * len(reports), 4.2), squeeze=False)
    for ax, (title, rep) in zip(axes[0], reports.items()):
        for m, v in rep["mpjpe_mm"].items():
            if v:
                ax.plot(rep["frames"], v, marker="o", ms=3, label=m)
        ax.set_title(f"{title} ({rep['windows']} windows)")
        ax.set_xlabel("frame (25 fps, 40 ms each)")
        ax.set_ylabel("MPJPE (mm)")
        ax.set_yscale("log")
        ax.grid(alpha=0.3, which="both")
        ax.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _plot_numpy(reports, path):
    """Minimal PNG (curves only, no text) when matplotlib is absent."""
    import struct
    import zlib
    h, w = 300, 400 * len(reports)
    img = np.full((h, w, 3), 255, np.uint8)
    colours = [(31, 119, 180), (255, 127, 14), (44, 160, 44), (214, 39, 40)]
    top = max(max(v) for r in reports.values() for v in r["mpjpe_mm"].values() if v)
    for p, rep in enumerate(reports.values()):
        for c, v in enumerate(rep["mpjpe_mm"].values()):
            if not v:
                continue
            xs = np.linspace(p * 400 + 20, p * 400 + 380, 2000)
            ys = np.interp(xs, np.linspace(p * 400 + 20, p * 400 + 380, len(v)), v)
            rows = (h - 20 - ys / top * (h - 40)).astype(int)
            img[np.clip(rows, 0, h - 1), xs.astype(int)] = colours[c % 4]
    raw = b"".join(b"\x00" + img[r].tobytes() for r in range(h))

    def chunk(tag, data):
        return struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data))
    png = (b"\x89PNG\r\n\x1a\n" + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
           + chunk(b"IDAT", zlib.compress(raw, 9)) + chunk(b"IEND", b""))
    with open(path, "wb") as fh:
        fh.write(png)


def body_reports(args, cfg, predictor, retimed, captured):
    """Every :data:`BODY_VARIANTS` body's curves and each model's sensitivity at 400 ms:
    the largest |error / captured body's error - 1|, in mm, per unit of body height, and per
    unit of motion (over the same ratio of zero velocity, whose error is how far that body's
    joints move in 400 ms; with zero velocity among ``--models``)."""
    out, sens, sens_h, sens_m = {}, {}, {}, {}
    chosen = args.body
    for variant in BODY_VARIANTS:
        args.body = variant
        r = run(args, cfg, predictor, retimed)
        height = float(np.median([c["height_factor"] for c in r["clips"]]))
        out[variant] = {"windows": r["windows"], "height_factor": round(height, 3),
                        "mpjpe_mm": r["mpjpe_mm"],
                        "mpjpe_root_relative_mm": r["mpjpe_root_relative_mm"]}
        ratios = {m: v[9] / captured["mpjpe_mm"][m][9] for m, v in r["mpjpe_mm"].items()
                  if v and len(v) >= 10}
        for m, ratio in ratios.items():
            sens[m] = max(sens.get(m, 0.0), abs(ratio - 1.0))
            sens_h[m] = max(sens_h.get(m, 0.0), abs(ratio / height - 1.0))
            if "zero_velocity" in ratios:
                sens_m[m] = max(sens_m.get(m, 0.0), abs(ratio / ratios["zero_velocity"] - 1.0))
    args.body = chosen
    rounded = lambda d: {m: round(v, 4) for m, v in d.items()}
    return {"variants": out, "sensitivity_400ms": rounded(sens),
            "sensitivity_400ms_per_height": rounded(sens_h),
            "sensitivity_400ms_per_motion": rounded(sens_m)}


def predictor_for(args):
    """The ONNX predictor of the learned models asked for (None when there are none)."""
    learned = [m for m in args.models if m in ("histrep", "deftnet")]
    if not learned:
        return None
    from deftnet_addon.core.predict import Predictor
    return Predictor(args.model_dir, threads=args.threads, models=learned,
                     pose_blend=not args.no_pose_blend)


def main(argv=None):
    args = parse(argv)
    args.mapping_joints = load_preset(args.mapping)[1] if args.mapping else None
    cfg = load_config(args.model_dir)
    predictor = predictor_for(args)
    t0 = time.time()
    variants = [False, True] if args.both else [args.retimed]
    reports = {}
    with _cluster.session(args):
        for rt in variants:
            name = "retimed" if rt else "original"
            rep = reports[name] = run(args, cfg, predictor, rt)
            if rep["windows"] == 0:
                raise SystemExit(
                    f"error: no {name} window under {args.data} has the history and "
                    f"{args.frames} future frames that {', '.join(args.models)} need (HistRep: "
                    f"{cfg['input_frames']} frames at {cfg['fps']:g} fps; DeFT-Net: that plus "
                    "one gait cycle + offset); use longer clips, fewer --frames or drop deftnet")
            if args.bodies:
                rep["bodies"] = body_reports(args, cfg, predictor, rt, rep)
    for name, rep in reports.items():
        if rep["skeleton"] == h36m_layout.SKELETON:
            what = f"the paper's 32-joint MPJPE (mm), {args.subject}, 256 windows per action"
        elif args.format == "h36m":
            what = ("19-canonical-joint MPJPE (mm), NOT the paper's 32-joint metric (the models "
                    "are not Human3.6M models)")
        else:
            what = "MPJPE (mm) per frame"
        print(table(rep, f"{args.format} {name} motion, {what}"))
        print()
        if "mpjpe_root_relative_mm" in rep:
            print(table(rep, f"{args.format} {name} motion, root-relative {what}",
                        "mpjpe_root_relative_mm"))
            print()
    print(f"({time.time() - t0:.1f} s)")
    out = reports if args.both else next(iter(reports.values()))
    if args.report:
        output_files.write_text(args.report, json.dumps(out, indent=1))
    if args.plot:
        plot(reports, args.plot)
    return out


if __name__ == "__main__":
    from deftnet_addon.core.errors import DeftNetError
    try:
        main()
        code = 0
    except (DeftNetError, OSError, ValueError) as exc:     # bad data, files or settings
        code = _cli.fail("evaluate.py", exc)
    except _cluster.ClusterError as exc:
        code = _cli.usage_error("evaluate.py", exc)
    except _cluster.Interrupted as exc:
        code = _cluster.interrupted("evaluate.py", exc)
    except SystemExit as exc:                 # usage (2) and the one-line stops above (text)
        code = _cli.stopped(exc)
    _cli.leave(code)
