"""Score the contact detector against force-plate heel strikes, and check it on mocap variants.

  python scripts/dev/evaluate_contacts.py [--truth CSV] [--holdout P1,P2,...] [--markers heel|ankle]
        [--mocap DIR] [--mocap-limit N] [--report FILE.json]

Needs a C3D reader (``pip install -r scripts/dev/evaluation-requirements.txt`` into a venv of
your own; the add-on never uses it). ``--truth`` is a CSV in the format of
``../shared/data/gait/fm_normative/heel_strikes.csv`` (file, subject, side, time_s, frame,
fps, heel_marker, toe_marker), its C3D files next to it. Each trial's markers (heel or
ankle, and toe, of both feet) go through ``core.contacts.find_contacts`` as recorded and as:

- ``treadmill``: a constant horizontal velocity (the trial's walking speed, backwards) added
  to every marker, so the stance foot slides back like on a belt and the body stays in place;
- ``slow`` / ``fast``: time-warped to 1.5x / 0.7x the duration;

each at the recorded rate and resampled to 30 and 24 fps. Only detections within half a
stride of a labelled strike are scored. Held-out people (``--holdout``, chosen before any
tuning) are reported first, then the people the detector was tuned on.

``--mocap DIR`` adds a consistency check on BVH clips (no force plates there): the right- and
left-foot contacts of each clip as recorded are the reference for its in-place version (root
motion removed frame by frame), its belt version and its 24 fps resampling; the lines give
how many reference contacts are found again within +-1 frame, the extras, and the clips
whose contacts do not alternate L/R; then how often the confidence flags as doubtful the
contacts that agree with the reference and the spurious ones.
"""
import argparse
import csv
import glob
import importlib.util
import json
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # scripts/
import _repo  # noqa: E402

from deftnet_addon.core.bvh import read_bvh                             # noqa: E402
from deftnet_addon.core.contact_scoring import match_strikes, summarize  # noqa: E402
from deftnet_addon.core.contacts import DOUBTFUL_BELOW, find_contacts    # noqa: E402
from deftnet_addon.core.features import canonical_positions, resample     # noqa: E402
from deftnet_addon.core.skeleton import CANONICAL_JOINTS                 # noqa: E402

GAIT = os.path.join(_repo.ROOT, "..", "shared", "data", "gait", "fm_normative")
HOLDOUT = ("NP1001", "NP1002", "NP1008")   # drawn (seeded) before any tuning; never tuned on
MS = (0.020, 0.040, 0.060)
RATES = (None, 30.0, 24.0)                 # None: the recorded rate
VARIANTS = {"overground": (1.0, False), "treadmill": (1.0, True), "slow": (1.5, False),
            "fast": (0.7, False), "treadmill slow": (1.5, True)}
UP_Z = (0.0, 0.0, 1.0)
SPURIOUS_S = 0.15                          # a contact this far from any reference one is spurious
_J = {name: i for i, name in enumerate(CANONICAL_JOINTS)}


def parse(argv=None):
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--truth", default=os.path.join(GAIT, "heel_strikes.csv"))
    ap.add_argument("--holdout", default=",".join(HOLDOUT),
                    help="people reported apart, first (comma-separated subject ids)")
    ap.add_argument("--markers", choices=("heel", "ankle"), default="heel",
                    help="foot point: heel marker (HEE) or ankle marker (ANK, like a rig)")
    ap.add_argument("--group", choices=("both", "tuning", "held-out"), default="both",
                    help="score only one group (tune while looking at 'tuning' only)")
    ap.add_argument("--mocap", help="folder of BVH clips (searched recursively)")
    ap.add_argument("--mocap-limit", type=int, default=0, help="at most N clips (0: all)")
    ap.add_argument("--report", help="write every figure as JSON here")
    return ap.parse_args(argv)


def read_truth(path):
    """Labelled strikes: {(file, side): [times]} and {file: subject}."""
    strikes, people = {}, {}
    with open(path, newline="") as fh:
        for row in csv.DictReader(fh):
            strikes.setdefault((row["file"], row["side"]), []).append(float(row["time_s"]))
            people[row["file"]] = row["subject"]
    return strikes, people


def read_c3d(path):
    """({label: (F, 3) metres, gaps interpolated}, fps) of a C3D file's point markers."""
    import ezc3d    # evaluation-only dependency (scripts/dev/evaluation-requirements.txt)
    c3d = ezc3d.c3d(path)
    labels = [s.strip() for s in c3d["parameters"]["POINT"]["LABELS"]["value"]]
    fps = float(c3d["parameters"]["POINT"]["RATE"]["value"][0])
    scale = {"mm": 0.001, "cm": 0.01, "m": 1.0}[
        c3d["parameters"]["POINT"]["UNITS"]["value"][0].strip()]
    points = np.transpose(c3d["data"]["points"][:3], (2, 1, 0)) * scale
    markers = {}
    for m, label in enumerate(labels):
        x = points[:, m].copy()
        ok = ~np.isnan(x).any(axis=1)
        if ok.sum() < 2:
            continue
        for k in range(3):
            x[:, k] = np.interp(np.arange(len(x)), np.flatnonzero(ok), x[ok, k])
        markers[label] = x
    return markers, fps


def belt_velocity(markers, fps):
    """A treadmill belt's velocity for this trial: the pelvis' mean horizontal velocity,
    reversed."""
    pelvis = np.mean([markers[m] for m in ("LASI", "RASI", "LPSI", "RPSI") if m in markers], 0)
    v = (pelvis[-1] - pelvis[0]) / ((len(pelvis) - 1) / fps)
    v[2] = 0.0
    return -v


def trial_variant(markers, fps, warp, belt, rate):
    """(markers, rate) of one variant: belt added, time-warped by ``warp``, at ``rate``."""
    out_rate = rate or fps
    t = np.arange(len(next(iter(markers.values()))))[:, None] / fps
    shift = belt_velocity(markers, fps)[None] * t if belt else 0.0
    return {m: resample(x + shift, fps, out_rate * warp, end_aligned=False)
            for m, x in markers.items()}, out_rate


def detect_side(markers, rate, side, point):
    """Detected contact times (s) of foot ``side`` (R/L) with its heel or ankle marker."""
    foot = markers[side + ("HEE" if point == "heel" else "ANK")]
    leg = float(np.median(np.linalg.norm(markers[side + "TRO"] - markers[side + "ANK"], axis=1)))
    found = find_contacts(foot, markers[side + "TOE"], rate, up=UP_Z, leg_length=leg)
    return found.frames / rate


def score_gait(args, strikes, people):
    """{group: {variant: {rate label: summary}}} for the held-out and the tuning people."""
    holdout = set(args.holdout.split(",")) if args.holdout else set()
    folder = os.path.dirname(os.path.abspath(args.truth))
    trials = {f: read_c3d(os.path.join(folder, f)) for f in sorted(people)}
    window = 0.5 * _median_stride(strikes)
    out = {}
    for group, members in (("held-out", holdout), ("tuning", set(people.values()) - holdout)):
        if args.group not in ("both", group):
            continue
        files = [f for f in trials if people[f] in members]
        out[group] = {}
        for name, (warp, belt) in VARIANTS.items():
            out[group][name] = {}
            for rate in RATES:
                offsets, extras = [], []
                for f in files:
                    markers, r = trial_variant(*trials[f], warp, belt, rate)
                    for side in "RL":
                        truth = np.array(strikes.get((f, side), [])) * warp
                        m = match_strikes(detect_side(markers, r, side, args.markers), truth,
                                          window * warp)
                        offsets.append(m.offsets)
                        extras.append(m.extras)
                tol = MS + ((1 / rate, 2 / rate) if rate else ())
                label = f"{rate:g} fps" if rate else "recorded"
                out[group][name][label] = summarize(np.concatenate(offsets),
                                                    np.concatenate(extras), tol)
    return out


def _median_stride(strikes):
    """Median time between two labelled strikes of the same foot in one trial."""
    gaps = [np.diff(sorted(t)) for t in strikes.values() if len(t) > 1]
    return float(np.median(np.concatenate(gaps))) if gaps else 1.1


def print_gait(results, people_by_group):
    """The force-plate tables, one per group."""
    for group, variants in results.items():
        print(f"\n== {group} people: {', '.join(sorted(people_by_group[group]))} ==")
        print(f"{'variant':<15} {'rate':<9} {'n':>3} {'20ms':>5} {'40ms':>5} {'60ms':>5} "
              f"{'1fr':>5} {'2fr':>5} {'median':>7} {'p10':>6} {'p90':>6} {'miss':>4} "
              f"{'extra':>5}")
        for name, rates in variants.items():
            for label, s in rates.items():
                h = [f"{100 * v:4.0f}%" for v in s["hits"].values()]
                h += ["    -"] * (5 - len(h))
                ms = [f"{1000 * s[k]:+.0f}" if np.isfinite(s[k]) else "-"
                      for k in ("median", "p10", "p90")]
                print(f"{name:<15} {label:<9} {s['n']:>3} {' '.join(h)} {ms[0]:>7} {ms[1]:>6} "
                      f"{ms[2]:>6} {s['misses']:>4} {s['extras']:>5}")


def clip_contacts(positions, fps):
    """{side: (contact times (s), confidences)} of canonical Y-up positions (F, 19, 3)."""
    out = {}
    for side in "rl":
        ankle, toe, hip = (positions[:, _J[f"{j}_{side}"]] for j in ("ankle", "toe", "hip"))
        leg = float(np.median(np.linalg.norm(hip - ankle, axis=1)))
        found = find_contacts(ankle, toe, fps, up=(0.0, 1.0, 0.0), leg_length=leg)
        out[side.upper()] = (found.frames / fps, found.confidence)
    return out


def clip_variants(positions, fps):
    """{name: (positions, fps)}: in place (root motion removed), on a belt, and at 24 fps."""
    hips = positions[:, _J["hips"]].copy()
    hips[:, 1] = 0.0
    t = np.arange(len(positions))[:, None] / fps
    belt = (hips[-1] - hips[0]) / max(t[-1, 0], 1e-9)
    at24 = lambda p: (resample(p, fps, 24.0, end_aligned=False), 24.0)
    in_place = positions - hips[:, None]
    return {"in place": (in_place, fps), "belt": (positions - (belt * t)[:, None], fps),
            "24 fps": at24(positions), "in place 24 fps": at24(in_place)}


def _alternates(contacts):
    events = sorted([(t, "R") for t in contacts["R"][0]] + [(t, "L") for t in contacts["L"][0]])
    sequence = "".join(side for _, side in events)
    return "RR" not in sequence and "LL" not in sequence


def check_mocap(folder, limit):
    """Totals per variant over the BVH clips: reference contacts, found again, extras, clips
    not alternating; and the confidences of contacts that agree with the reference (within
    one frame) and of spurious ones (no reference contact within SPURIOUS_S)."""
    files = sorted(glob.glob(os.path.join(folder, "**", "*.bvh"), recursive=True))
    files = files[:limit] if limit else files
    totals = {"recorded": dict(reference=0, found=0, extras=0, not_alternating=0)}
    confidence = {"agreeing": [], "spurious": []}
    for path in files:
        motion = read_bvh(path)
        positions = canonical_positions(motion)
        ref = clip_contacts(positions, motion.fps)
        totals["recorded"]["not_alternating"] += not _alternates(ref)
        for name, (pos, fps) in clip_variants(positions, motion.fps).items():
            got = clip_contacts(pos, fps)
            row = totals.setdefault(name, dict(reference=0, found=0, extras=0, not_alternating=0))
            row["not_alternating"] += not _alternates(got)
            for side in "RL":
                (ref_t, _), (got_t, got_c) = ref[side], got[side]
                gaps = np.diff(ref_t)
                m = match_strikes(got_t, ref_t, 0.5 * np.median(gaps) if len(gaps) else 0.5)
                row["reference"] += len(ref_t)
                row["found"] += int(np.sum(np.abs(m.offsets) <= 1.0 / fps + 1e-9))
                row["extras"] += int(m.extras.sum())
                gap = (np.abs(got_t[:, None] - ref_t[None]).min(axis=1) if len(ref_t)
                       else np.full(len(got_t), np.inf))
                confidence["agreeing"].extend(got_c[gap <= 1.0 / fps + 1e-9])
                confidence["spurious"].extend(got_c[gap > SPURIOUS_S])
    return len(files), totals, confidence


def print_confidence(confidence):
    """How often agreeing and spurious contacts are flagged doubtful."""
    for kind, values in confidence.items():
        v = np.asarray(values)
        if len(v):
            print(f"confidence of {kind} contacts: {len(v)}, median {np.median(v):.2f}, "
                  f"{100 * np.mean(v < DOUBTFUL_BELOW):.1f} % below {DOUBTFUL_BELOW} (doubtful)")


def main(argv=None):
    args = parse(argv)
    if importlib.util.find_spec("ezc3d") is None:
        print("evaluate_contacts: needs the C3D reader ezc3d: pip install -r "
              "scripts/dev/evaluation-requirements.txt (in a venv of your own)", file=sys.stderr)
        return 1
    try:
        strikes, people = read_truth(args.truth)
    except (OSError, KeyError, ValueError) as err:
        print(f"evaluate_contacts: cannot read the labelled strikes {args.truth}: {err}",
              file=sys.stderr)
        return 1
    holdout = set(args.holdout.split(",")) if args.holdout else set()
    groups = {"held-out": holdout & set(people.values()),
              "tuning": set(people.values()) - holdout}
    try:
        results = score_gait(args, strikes, people)
    except (OSError, KeyError) as err:
        print(f"evaluate_contacts: a trial cannot be scored (missing file or marker): {err}",
              file=sys.stderr)
        return 1
    print(f"contacts vs force plates ({args.truth}), foot point: {args.markers} marker; "
          f"hits = fraction of labelled strikes within the tolerance")
    print_gait(results, groups)
    report = {"gait": results, "markers": args.markers}
    if args.mocap:
        n, totals, confidence = check_mocap(args.mocap, args.mocap_limit)
        print(f"\n== mocap consistency: {n} clips of {args.mocap} "
              f"(reference = contacts of each clip as recorded) ==")
        for name, row in totals.items():
            found = (f"{row['found']}/{row['reference']} found within +-1 frame, "
                     f"{row['extras']} extras, " if name != "recorded" else "")
            print(f"{name:<16} {found}{row['not_alternating']} clips not alternating L/R")
        print_confidence(confidence)
        report["mocap"] = {"clips": n, **totals}
    if args.report:
        with open(args.report, "w") as fh:
            json.dump(report, fh, indent=2, default=float)
            fh.write("\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
