"""Per-frame MPJPE of the predictors on held-out motion (numpy + onnxruntime only).

  python scripts/evaluate.py --data ../shared/data/mocap --format bvh [--retimed | --both]
        [--models zero_velocity,constant_velocity,histrep,deftnet] [--frames 25]
        [--report FILE.json] [--plot FILE.png] [--model-dir DIR]

``--format bvh`` evaluates the test part of the models' split (``models.json``) found under
DIR (every BVH when none matches, or with ``--all-files``); ``--format h36m`` reads the
exponential-map layout (S*/<action>_<subact>.txt) and uses the paper's test subject S5 and
256 seeded windows per action. Every model is scored on the *same* windows: those with
enough history for the most demanding requested model (DeFT's dual window). Errors are
the mean Euclidean distance (mm) over the 19 canonical joints, frame k = 40*k ms after
the last observed pose (the hips trajectory is included). ``--retimed`` evaluates motion
re-timed on detected contacts (or on ``--anchors`` for h36m); ``--both`` writes
``{"original": report, "retimed": report}``.
"""
import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _core_import  # noqa: E402,F401

from deftnet_addon.core import h36m, mocap                        # noqa: E402
from deftnet_addon.core.anchors import anchor_key, read_anchors   # noqa: E402
from deftnet_addon.core.config import history_shift, load_config  # noqa: E402
from deftnet_addon.core.features import canonical_positions, resample  # noqa: E402
from deftnet_addon.core.period import period_from_contacts        # noqa: E402
from deftnet_addon.core.retime import resolve_period, retime_motion  # noqa: E402

ALL_MODELS = ("zero_velocity", "constant_velocity", "histrep", "deftnet")
TABLE_FRAMES = (1, 3, 5, 8, 9, 10, 15, 20, 25)


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__, formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--format", choices=("bvh", "h36m"), default="bvh")
    ap.add_argument("--retimed", action="store_true")
    ap.add_argument("--both", action="store_true", help="original and re-timed in one report")
    ap.add_argument("--models", default=",".join(ALL_MODELS))
    ap.add_argument("--frames", type=int, default=25)
    ap.add_argument("--report")
    ap.add_argument("--plot")
    ap.add_argument("--model-dir", default=None)
    ap.add_argument("--stride", type=int, default=1, help="bvh: frames between window ends")
    ap.add_argument("--all-files", action="store_true", help="bvh: ignore the split")
    ap.add_argument("--part", default="test", choices=("test", "validation", "train"),
                    help="bvh: which part of the split to evaluate (default test)")
    ap.add_argument("--anchors", help="h36m: authors' anchor CSV (else contacts are detected)")
    ap.add_argument("--skeleton", default=None, help="h36m skeleton JSON")
    ap.add_argument("--actions", default=None, help="h36m: comma list (default all 15)")
    ap.add_argument("--subject", default="S5")
    ap.add_argument("--threads", type=int, default=2)
    args = ap.parse_args(argv)
    args.models = [m.strip() for m in args.models.split(",") if m.strip()]
    bad = [m for m in args.models if m not in ALL_MODELS]
    if bad:
        ap.error("unknown model(s) " + ", ".join(bad) + "; choose from " + ", ".join(ALL_MODELS))
    return args


# ---------------------------------------------------------------- clips
def bvh_clips(args, cfg, retimed):
    files = mocap.list_bvh(args.data)
    if not files:
        raise SystemExit(f"no .bvh files under {args.data}")
    test = [f for f in files if mocap.split_of(f, cfg.get("split", {})) == args.part]
    chosen = files if (args.all_files or not test) else test
    clips = []
    for rel in chosen:
        try:
            c = mocap.load_bvh_clip(os.path.join(args.data, rel), cfg["fps"], retimed)
        except ValueError as exc:
            print(f"  skipped {rel}: {exc}", file=sys.stderr)
            continue
        c.name = rel
        clips.append(c)
    return clips, (f"{args.part} split" if chosen is test else "all files")


def h36m_clips(args, cfg, retimed):
    skel_path = args.skeleton or os.path.join(os.path.dirname(os.path.abspath(args.data)),
                                              "h36m_skeleton.json")
    if not os.path.isfile(skel_path):
        skel_path = os.path.join(_core_import.ROOT, "..", "shared", "data", "h36m_skeleton.json")
    sk = h36m.load_skeleton(skel_path)
    actions = args.actions.split(",") if args.actions else h36m.ACTIONS
    files = h36m.list_files(args.data, [args.subject], actions)
    anchors = read_anchors(args.anchors) if args.anchors else {}
    out = {}
    for (subj, action, sub), path in files.items():
        rows = h36m.read_expmap(path)
        motion = h36m.to_motion(rows, sk, fps=50.0)
        key = anchor_key(subj, action, sub)
        if key in anchors:
            period50, contacts = anchors[key]
            contacts = np.unique(np.asarray(contacts, np.float64))
            src = "anchors"
        else:
            pos50 = canonical_positions(motion)
            contacts = mocap.right_foot_contacts(pos50, 50.0).astype(np.float64)
            period50 = resolve_period(contacts) if len(contacts) >= 2 else None
            src = "contacts"
        if retimed:
            if period50 is None:
                print(f"  skipped {path}: no contacts to re-time", file=sys.stderr)
                continue
            motion = retime_motion(motion, contacts, float(period50), up=(0.0, 1.0, 0.0)).motion
            period = float(period50) * cfg["fps"] / 50.0
        else:
            period = period_from_contacts(contacts, 50.0, cfg["fps"]) if len(contacts) >= 2 else np.nan
        pos = canonical_positions(motion)[::2].astype(np.float64)      # rows 0, 2, 4, ... (A.2)
        out[(action, sub)] = mocap.Clip(f"{subj}/{action}_{sub}", pos, float(period), src,
                                        contacts / 2.0, 50.0, retimed)
    return out


# ---------------------------------------------------------------- evaluation
def shifts_for(models, cfg, period):
    need = cfg["input_frames"]
    shift = None
    if "deftnet" in models:
        if not np.isfinite(period):
            return None, None
        shift = history_shift(cfg["models"]["deftnet"], period)
        need += shift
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
            h = hist[:, -n_input:] if name == "histrep" else hist
            parts = [predictor.rollout_yup(name, h[i:i + 512], frames,
                                           shift[i:i + 512] if name == "deftnet" else None)
                     for i in range(0, len(h), 512)]
            out[name] = np.concatenate(parts)
    return out


def evaluate_windows(items, models, predictor, cfg, frames):
    """items: list of (clip, ends, shift). Returns per-model (W, frames) errors, in world
    space and root-relative (each pose minus its own hips, as the paper's metric)."""
    errs = {m: [] for m in models}
    rel = {m: [] for m in models}
    n = cfg["input_frames"]
    for clip, ends, shift in items:
        if len(ends) == 0:
            continue
        need = n + (shift or 0)
        hist = clip.positions[ends[:, None] - need + 1 + np.arange(need)[None, :]]
        gt = clip.positions[ends[:, None] + 1 + np.arange(frames)[None, :]]
        sh = None if shift is None else np.full(len(ends), shift)
        preds = predict_all(models, predictor, hist, sh, frames, n)
        for m, p in preds.items():
            errs[m].append(np.linalg.norm(p - gt, axis=-1).mean(axis=-1))
            rel[m].append(np.linalg.norm((p - p[:, :, :1]) - (gt - gt[:, :, :1]),
                                         axis=-1).mean(axis=-1))

    def cat(d):
        return {m: np.concatenate(v) if v else np.zeros((0, frames)) for m, v in d.items()}
    return cat(errs), cat(rel)


def run(args, cfg, predictor, retimed):
    frames = args.frames
    items, clips_info = [], []
    if args.format == "bvh":
        clips, chosen = bvh_clips(args, cfg, retimed)
        for c in clips:
            need, shift = shifts_for(args.models, cfg, c.period)
            if need is None:
                continue
            ends = mocap.window_ends(len(c.positions), need, frames, args.stride)
            items.append((c, ends, shift))
            clips_info.append({"clip": c.name, "frames": int(len(c.positions)),
                               "period": round(c.period, 2), "windows": int(len(ends))})
        protocol = f"bvh {chosen}, window stride {args.stride}"
    else:
        by_key = h36m_clips(args, cfg, retimed)
        chosen = "S5"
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
                items.append((c, ends[ok], shift))
                clips_info.append({"clip": c.name, "frames": int(len(c.positions)),
                                   "period": round(c.period, 2), "windows": int(ok.sum())})
        protocol = (f"h36m {args.subject}, 256 seeded windows per action "
                    f"({skipped} dropped: start < 0 with DeFT's longer history)")
    errs, rel = evaluate_windows(items, args.models, predictor, cfg, frames)
    w = len(next(iter(errs.values())))
    return {"fps": cfg["fps"], "windows": int(w), "frames": list(range(1, frames + 1)),
            "mpjpe_mm": {m: [round(float(v), 3) for v in e.mean(axis=0)] if len(e) else []
                         for m, e in errs.items()},
            "mpjpe_root_relative_mm": {m: [round(float(v), 3) for v in e.mean(axis=0)]
                                       if len(e) else [] for m, e in rel.items()},
            "retimed": retimed, "protocol": protocol,
            "metric": "mean Euclidean error over the 19 canonical joints (mm), hips trajectory "
                      "included",
            "clips": clips_info}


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


def main(argv=None):
    args = parse(argv)
    cfg = load_config(args.model_dir)
    predictor = None
    learned = [m for m in args.models if m in ("histrep", "deftnet")]
    if learned:
        from deftnet_addon.core.predict import Predictor
        predictor = Predictor(args.model_dir, threads=args.threads, models=learned)
    t0 = time.time()
    variants = [False, True] if args.both else [args.retimed]
    reports = {}
    for rt in variants:
        name = "retimed" if rt else "original"
        reports[name] = run(args, cfg, predictor, rt)
        print(table(reports[name], f"{args.format} {name} motion, MPJPE (mm) per frame"))
        print()
        print(table(reports[name], f"{args.format} {name} motion, root-relative MPJPE (mm)",
                    "mpjpe_root_relative_mm"))
        print()
    print(f"({time.time() - t0:.1f} s)")
    out = reports if args.both else next(iter(reports.values()))
    if args.report:
        with open(args.report, "w", encoding="utf-8") as fh:
            json.dump(out, fh, indent=1)
    if args.plot:
        plot(reports, args.plot)
    return out


if __name__ == "__main__":
    main()
