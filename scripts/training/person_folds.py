"""Leave one person out: train HistRep without each known person in turn, score that person.

  python scripts/training/person_folds.py --data ../shared/data --out DIR
        [--people cmu03,cmu05,...] [--cache DIR] [-- TRAIN.PY OPTIONS]

The people are the groups named in ``models.json`` ``split.people`` (CMU subjects: each
subject is one person). Fold *p* trains on every Bandai-Namco training style and every
other person, stops early on the Bandai-Namco validation styles, and scores person *p*
(all of their clips) and the Bandai-Namco test styles, original and re-timed, with
``scripts/evaluate.py`` (zero velocity, constant velocity and the fold's HistRep on the
same windows), so each fold has its own generalisation gap: the person's error at 400 ms
over the held-out styles' walking. Writes DIR/<person>/ (the fold's model, log and report)
and DIR/folds.json (each person's curves and gaps).
"""
import argparse
import json
import os
import sys

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, HERE)
import train  # noqa: E402
from datasets import ROOT  # noqa: E402

from deftnet_addon.core.config import load_config  # noqa: E402


def fold_split(split, person):
    """The split of the fold without ``person``: {"test", "validation", "train"} patterns."""
    groups = split["groups"]
    people = split["people"]
    others = [pat for p in people if p != person for pat in groups[p]]
    mine = set(pat for p in people for pat in groups[p])
    return {"test": list(groups[person]) + [pat for pat in split["test"] if pat not in mine],
            "validation": [pat for pat in split["validation"] if pat not in mine],
            "train": [pat for pat in split["train"] if pat not in mine] + others}


def main(argv=None):
    argv = sys.argv[1:] if argv is None else argv
    extra = argv[argv.index("--") + 1:] if "--" in argv else []
    argv = argv[:argv.index("--")] if "--" in argv else argv
    ap = argparse.ArgumentParser(description=__doc__,
                                 formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--data", required=True)
    ap.add_argument("--out", required=True)
    ap.add_argument("--people", default=None, help="comma list (default: split.people)")
    ap.add_argument("--cache", default=None, help="train.py --cache")
    args = ap.parse_args(argv)
    split = load_config()["split"]
    people = args.people.split(",") if args.people else split["people"]
    unknown = [p for p in people if p not in split["people"]]
    if unknown:
        raise SystemExit(f"error: unknown person(s) {', '.join(unknown)}; known: "
                         + ", ".join(split["people"]))
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    import evaluate
    summary = {}
    for person in people:
        folder = os.path.join(args.out, person)
        os.makedirs(folder, exist_ok=True)
        split_path = os.path.join(folder, "split.json")
        with open(split_path, "w", encoding="utf-8") as fh:
            json.dump(fold_split(split, person), fh, indent=1)
        print(f"fold {person}: training", flush=True)
        fit = train.main(["--model", "histrep", "--data", args.data, "--out", folder,
                          "--split", split_path, "--variant", "both"]
                         + (["--cache", args.cache] if args.cache else []) + extra)
        report = evaluate.main(["--data", args.data, "--model-dir", folder, "--part", "test",
                                "--both", "--threads", "1",
                                "--models", "zero_velocity,constant_velocity,histrep",
                                "--report", os.path.join(folder, "evaluation.json")])
        styles = split["gap"]["styles"]
        summary[person] = {"val_mpjpe_mm": fit["val_mpjpe_mm"], "best_epoch": fit["best_epoch"]}
        for name, r in report.items():
            mine, base = r["groups"].get(person), r["groups"].get(styles)
            summary[person][name] = {"person": mine, styles: base, "gap_400ms": {
                m: round(v[9] / base["mpjpe_mm"][m][9], 3)
                for m, v in mine["mpjpe_mm"].items()} if mine and base else None}
        with open(os.path.join(args.out, "folds.json"), "w", encoding="utf-8") as fh:
            json.dump(summary, fh, indent=1)
    return summary


if __name__ == "__main__":
    main()
