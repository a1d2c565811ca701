"""Fit the calibrated pose blend (``deftnet_addon/core/pose_blend.py``) on the validation part.

  python scripts/training/fit_pose_blend.py --data ../shared/data --model-dir DIR
        --out MODELS.json [--report FIT.json] [--bands 0.02,0.04,0.08] [--stride 1]

numpy + onnxruntime only. Each model of DIR (its ``pose_blend`` weights, if any, ignored)
forecasts 25 frames from every window of the validation part's clips, original and re-timed
(the windows evaluate.py scores: DeFT-Net's longer history for both). Per future frame the
weights of the blend are the least-squares fit of the true root-relative pose, the people
of ``split.people`` and the other (style) clips weighing equally, with a small ridge towards
the model alone (a = 1, b = 0) so that a band with few windows keeps the model's own
forecast. DeFT-Net (the dual window, which has the gait cycle) gets a row of weights per
periodicity band (``--bands``: edges in leg lengths, 0.02 = 19 mm on the canonical body's
971 mm legs); HistRep gets one row and no previous-cycle term.

A model keeps its weights only if, on the validation part, the blended forecast lowers the
mean error over the 25 frames of every group (each person, the styles), world and
root-relative, original and re-timed, and raises no group's frame 1 by more than 0.1 mm;
the report says which rule failed otherwise. The numbers are in-sample (fitted on the same
windows); the report's ``cross_fitted`` rows fit on the people and score the styles and the
reverse. Writes MODELS.json (DIR's models.json with the kept ``pose_blend`` entries).
"""
import argparse
import copy
import fnmatch
import json
import os
import sys

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))                  # scripts/: _cli, _repo, evaluate
import _cli  # noqa: E402
import _repo  # noqa: E402,F401  (the repository root on sys.path)
import evaluate  # noqa: E402

from deftnet_addon.core import body, mocap, output_files, pose_blend  # noqa: E402
from deftnet_addon.core.config import (CANONICAL_SKELETON, load_config, shift_cycle,  # noqa: E402
                                       skeleton_of)
from deftnet_addon.core.metrics import mpjpe_per_window  # noqa: E402

FRAMES = 25
RIDGE = 1e-3                    # of the mean design diagonal, towards the model alone
FRAME1_SLACK_MM = 0.1


def parse(argv=None):
    ap = _cli.Parser(description=__doc__.split("\n\n")[0],
                     formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--model-dir", required=True)
    ap.add_argument("--out", required=True, help="models.json to write (never DIR's own)")
    ap.add_argument("--report", help="the fit's figures (JSON)")
    ap.add_argument("--bands", default="0.02,0.04,0.08",
                    help="periodicity band edges in leg lengths, increasing (DeFT-Net's rows)")
    ap.add_argument("--stride", type=_cli.positive_int, default=1)
    ap.add_argument("--threads", type=_cli.positive_int, default=2)
    args = ap.parse_args(argv)
    try:
        args.bands = [float(x) for x in args.bands.split(",") if x.strip()]
    except ValueError:
        ap.error(f"--bands must be numbers, got {args.bands!r}")
    if any(b <= 0 for b in args.bands) or np.any(np.diff(args.bands) <= 0):
        ap.error("--bands must be positive and increasing")
    if args.report and _cli.same_file(args.out, args.report):
        ap.error("--out and --report must be two files")
    return args


def refuse_overwriting_inputs(args, cfg):
    """Stop (one line) when --out or --report names the model directory's models.json or a
    model file: the inputs are never written."""
    inputs = [os.path.join(cfg["_dir"], "models.json")] + [
        os.path.join(cfg["_dir"], m["file"]) for m in cfg["models"].values() if "file" in m]
    for flag, path in (("--out", args.out), ("--report", args.report)):
        if path and any(_cli.same_file(path, p) for p in inputs):
            raise SystemExit(f"error: {flag} {path} is one of the model directory's own files; "
                             "write the fitted models.json elsewhere")


def group_of(name, split):
    """The person (a ``split.people`` group) whose patterns match ``name``, else "styles"."""
    for person in split.get("people", ()):
        if any(fnmatch.fnmatch(name, p) for p in split["groups"].get(person, ())):
            return person
    return "styles"


def collect(args, cfg, predictor, models):
    """Every validation window, original and re-timed: {"group", "variant", "gt", "history",
    "cycle", model: unblended forecast, "bones " + model: the performer's bone lengths the
    predictor gives that model's forecast} as arrays over windows."""
    files = [f for f in mocap.list_bvh(args.data, (".bvh",))
             if mocap.split_of(f, cfg.get("split", {})) == "validation"]
    if not files:
        raise SystemExit(f"error: no validation clip of the models' split under {args.data}")
    out = {k: [] for k in ("group", "variant", "gt", "history", "cycle", *models,
                           *(f"bones {m}" for m in models))}
    for n, rel in enumerate(files):
        for variant in ("original", "retimed"):
            try:
                c = evaluate.load_clip(os.path.join(args.data, rel), cfg, variant == "retimed")
            except ValueError as exc:
                print(f"  skipped {rel} ({variant}): {exc}", file=sys.stderr)
                continue
            need, shift = evaluate.shifts_for(models, cfg, c.period)
            if need is None:
                continue
            ends = mocap.window_ends(len(c.positions), need, FRAMES, args.stride)
            if len(ends) == 0:
                continue
            hist = c.positions[ends[:, None] - need + 1 + np.arange(need)[None, :]]
            sh = np.full(len(ends), shift)
            pred = evaluate.predict_all(models, predictor, hist, sh, FRAMES, cfg["input_frames"])
            out["gt"].append(c.positions[ends[:, None] + 1 + np.arange(FRAMES)[None, :]])
            out["history"].append(hist)
            out["cycle"].append(shift_cycle(cfg["models"]["deftnet"], sh) if "deftnet" in models
                                else np.zeros(len(ends), np.int64))
            out["group"] += [group_of(os.path.basename(rel), cfg["split"])] * len(ends)
            out["variant"] += [variant] * len(ends)
            for m in models:
                out[m].append(pred[m])
                seen = hist if m == "deftnet" else hist[:, -cfg["input_frames"]:]
                out[f"bones {m}"].append(body.bone_lengths(seen))
        print(f"\r  validation clips {n + 1}/{len(files)}", end="", file=sys.stderr, flush=True)
    print(file=sys.stderr)
    histories = out.pop("history")
    longest = max(h.shape[1] for h in histories)
    # histories differ in length (each clip's cycle): keep the newest frames, padded in front
    out["history"] = np.concatenate([np.concatenate(
        (np.repeat(h[:, :1], longest - h.shape[1], axis=1), h), axis=1) for h in histories])
    return {k: (np.array(v) if k in ("group", "variant") else
                v if k == "history" else np.concatenate(v)) for k, v in out.items()}


def design(data, model, bands, cycle_term):
    """Per window: the band, and the columns (m - z, [r - z]) and target (y - z), root-relative."""
    rel = lambda x: x - x[:, :, :1]
    h = data["history"]
    z = rel(h[:, -1:])
    cols = [rel(data[model]) - z]
    if cycle_term:
        band = pose_blend.periodicity_band(h, data["cycle"], data[f"bones {model}"], bands)
        cols.append(rel(pose_blend.previous_cycle(h, data["cycle"], FRAMES)) - z)
    else:
        band = np.zeros(len(h), np.int64)
    return band, cols, rel(data["gt"]) - z


def fit(band, cols, target, groups, mask, n_bands):
    """(bands, frames, k) weights: per band and frame, the groups' mean squared errors summed."""
    k = len(cols)
    A = np.zeros((n_bands, FRAMES, k, k))
    B = np.zeros((n_bands, FRAMES, k))
    for g in np.unique(groups[mask]):
        sel = mask & (groups == g)
        norm = sel.sum() * cols[0][0, 0].size
        for bi in range(n_bands):
            s = sel & (band == bi)
            if not s.any():
                continue
            X = np.stack([c[s] for c in cols], axis=-1)                    # (W, T, J, 3, k)
            A[bi] += np.einsum("wtjdk,wtjdl->tkl", X, X) / norm
            B[bi] += np.einsum("wtjdk,wtjd->tk", X, target[s]) / norm
    identity = np.zeros(k)
    identity[0] = 1.0
    lam = RIDGE * np.mean(np.trace(A.sum(axis=0), axis1=1, axis2=2)) / k
    return np.linalg.solve(A + lam * np.eye(k), (B + lam * identity)[..., None])[..., 0]


def weights_entry(W, bands, cycle_term):
    """A ``pose_blend`` entry of models.json from fitted (bands, frames, k) weights."""
    r = lambda x: [[round(float(v), 4) for v in row] for row in x]
    if not cycle_term:
        return {"model": r(W[:1, :, 0])[0]}
    return {"bands_leg": bands, "model": r(W[:, :, 0]), "previous_cycle": r(W[:, :, 1])}


def scores(data, forecast, sel):
    """(mean world, mean root-relative, frame 1 world) over the windows ``sel``."""
    p, g = forecast[sel], data["gt"][sel]
    world = mpjpe_per_window(p, g)
    rel = mpjpe_per_window(p - p[:, :, :1], g - g[:, :, :1])
    return float(world.mean()), float(rel.mean()), float(world[:, 0].mean())


def judge(data, model, forecast, cross, groups, variants):
    """(rows, failed): each group's scores alone / blended / cross-fitted, and the rule's
    failures (a mean that rises, a frame 1 that rises by more than the slack)."""
    rows, failed = {}, []
    for g in np.unique(groups):
        for v in ("original", "retimed"):
            sel = (groups == g) & (variants == v)
            if not sel.any():
                continue
            before, after = scores(data, data[model], sel), scores(data, forecast, sel)
            row = {"model_alone": [round(x, 2) for x in before],
                   "blended": [round(x, 2) for x in after]}
            side = "styles" if g == "styles" else "people"
            if side in cross:
                row["cross_fitted"] = [round(x, 2) for x in scores(data, cross[side], sel)]
            rows[f"{g} {v}"] = row
            if after[0] > before[0] or after[1] > before[1]:
                failed.append(f"{g} {v}: mean {before[0]:.1f}/{before[1]:.1f} -> "
                              f"{after[0]:.1f}/{after[1]:.1f} mm (world/root-relative)")
            if after[2] > before[2] + FRAME1_SLACK_MM:
                failed.append(f"{g} {v}: frame 1 {before[2]:.2f} -> {after[2]:.2f} mm")
    return rows, failed


def blended(data, model, entry):
    """The model's forecasts blended with ``entry``'s weights, as the predictor blends them."""
    return pose_blend.blend_pose(data[model], data["history"], entry, data[f"bones {model}"],
                                 data["cycle"] if "previous_cycle" in entry else None)


def main(argv=None):
    args = parse(argv)
    cfg = load_config(args.model_dir)
    refuse_overwriting_inputs(args, cfg)
    if skeleton_of(cfg) != CANONICAL_SKELETON:
        raise SystemExit(f"error: the models in {args.model_dir} are for the {skeleton_of(cfg)} "
                         "skeleton; the pose blend is for the canonical-joint models")
    from deftnet_addon.core.predict import Predictor
    models = [m for m in ("histrep", "deftnet") if m in cfg["models"]]
    predictor = Predictor(args.model_dir, threads=args.threads, models=models,
                          pose_blend=False)                       # the networks' own forecasts
    data = collect(args, cfg, predictor, models)
    groups, variants = data["group"], data["variant"]
    out_cfg = copy.deepcopy({k: v for k, v in cfg.items() if k != "_dir"})
    report = {"bands_leg": args.bands, "windows": {}, "models": {}}
    for g in np.unique(groups):
        for v in ("original", "retimed"):
            report["windows"][f"{g} {v}"] = int(((groups == g) & (variants == v)).sum())
    for m in models:
        cycle_term = bool(cfg["models"][m].get("dual_window"))
        n_bands = len(args.bands) + 1 if cycle_term else 1
        band, cols, target = design(data, m, args.bands, cycle_term)

        def fitted(mask):
            W = fit(band, cols, target, groups, mask, n_bands)
            return weights_entry(W, args.bands, cycle_term)
        entry = fitted(np.ones(len(groups), dtype=bool))
        people = groups != "styles"
        # cross-fitted: the weights of the other side (people <-> styles) on each side
        cross = {side: blended(data, m, fitted(~mask)) for side, mask in
                 (("people", people), ("styles", ~people)) if mask.any() and (~mask).any()}
        rows, failed = judge(data, m, blended(data, m, entry), cross, groups, variants)
        kept = not failed
        report["models"][m] = {"kept": kept, "failed": failed, "weights": entry,
                               "scores (mean world, mean root-relative, frame 1 world)": rows}
        if kept:
            out_cfg["models"][m]["pose_blend"] = dict(
                {"about": "pose blend fitted on the validation part by "
                          "scripts/training/fit_pose_blend.py (deftnet_addon/core/pose_blend.py)"},
                **entry)
        else:
            out_cfg["models"][m].pop("pose_blend", None)
        print(f"{m}: {'kept' if kept else 'not kept: ' + '; '.join(failed)}")
        for name, row in rows.items():
            print(f"  {name:22s} model {row['model_alone']}  blended {row['blended']}"
                  + (f"  cross-fitted {row['cross_fitted']}" if "cross_fitted" in row else ""))
    output_files.write_text(args.out, json.dumps(out_cfg, indent=2) + "\n")
    if args.report:
        output_files.write_text(args.report, json.dumps(report, indent=1) + "\n")
    return report


if __name__ == "__main__":
    from deftnet_addon.core.errors import DeftNetError
    try:
        main()
        code = 0
    except (DeftNetError, OSError, ValueError) as exc:     # bad data, files or models
        code = _cli.fail("fit_pose_blend.py", exc)
    except SystemExit as exc:                 # usage (2) and the one-line stops (text)
        code = _cli.stopped(exc)
    _cli.leave(code)
