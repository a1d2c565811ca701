"""CI smoke test of the training pipeline: a few steps on two clips, ONNX export, parity.

  python scripts/training/smoke_test.py [--data ../shared/data/mocap]

Trains tiny HistRep and DeFT-Net models for a few iterations on one training and one
validation clip, exports both to ONNX (train.py fails when the onnxruntime output differs
from PyTorch by 1e-3 mm or more), then runs them through the add-on's Predictor. Exits
non-zero on any failure.
"""
import argparse
import os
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


def main():
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--data", default=os.path.join(os.path.dirname(ROOT), "shared", "data", "mocap"))
    args = ap.parse_args()
    if not os.path.isdir(args.data):
        # the same rule as the Blender suite's real-mocap tests: no shared data, no run
        print(f"SKIP: shared mocap folder not found at {args.data} (pass --data DIR)")
        return 0
    for rel in (TRAIN, VAL):
        if not os.path.isfile(os.path.join(args.data, rel)):
            print(f"FAIL: missing data file {os.path.join(args.data, rel)}")
            return 1
    out = tempfile.mkdtemp(prefix="deftnet_smoke_")
    failures, passed = 0, 0
    for model in ("histrep", "deftnet"):
        try:
            s = train.main(["--model", model, "--data", args.data, "--out", out,
                            "--train-files", TRAIN, "--val-files", VAL, "--epochs", "2",
                            "--max-steps", "4", "--d-model", "32", "--num-stage", "1",
                            "--threads", "2"])
            assert s["onnx_parity_max_abs_mm"] < 1e-3
            passed += 1
            print(f"ok: {model} trained {s['epochs_run']} epoch(s), parity "
                  f"{s['onnx_parity_max_abs_mm']:.2e} mm")
        except Exception:                                          # noqa: BLE001
            traceback.print_exc()
            print(f"FAIL: {model} training/export")
            failures += 1
    if failures == 0:
        try:
            from deftnet_addon.core.bvh import read_bvh
            from deftnet_addon.core.features import canonical_positions
            from deftnet_addon.core.predict import Predictor
            pred = Predictor(out, threads=1)
            pos = canonical_positions(read_bvh(os.path.join(args.data, VAL)))
            for model in ("histrep", "deftnet"):
                p = pred.predict(pos, 30.0, model, up_axis=1, unit_to_mm=10.0)
                assert p.positions.shape == (25, 19, 3) and np.isfinite(p.positions).all()
            passed += 1
            print("ok: Predictor runs both exported models")
        except Exception:                                          # noqa: BLE001
            traceback.print_exc()
            print("FAIL: predictor on exported models")
            failures += 1
    print(f"{passed} passed, {failures} failed")
    return 1 if failures else 0


if __name__ == "__main__":
    sys.exit(main())
