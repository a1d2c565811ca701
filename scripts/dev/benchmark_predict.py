"""Latency and throughput of the shipped predictors (numpy + onnxruntime).

  python scripts/dev/benchmark_predict.py [--model-dir DIR] [--bvh FILE] [--repeats 200] [--json FILE]

Prints, for each model and 1 and 2 intra-op threads: the median latency of one 10-frame
prediction at batch 1 (graph only, and with input assembly), of a 25-frame rollout (three
passes), and the throughput of baking a whole action in batches (predictions per second,
each a 25-frame rollout, plus graph passes per second).
"""
import argparse
import json
import os
import sys
import time

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # scripts/
import _repo  # noqa: E402

from deftnet_addon.core.bvh import read_bvh                  # noqa: E402
from deftnet_addon.core.config import canonical_bones        # noqa: E402
from deftnet_addon.core.features import canonical_positions, resample, world_to_yup_mm  # noqa: E402
from deftnet_addon.core.predict import Predictor, onnxruntime_version  # noqa: E402
from deftnet_addon.core.windows import model_inputs          # noqa: E402

DEFAULT_BVH = os.path.join(os.path.dirname(_repo.ROOT), "shared", "data", "mocap",
                           "bandai_namco", "dataset-2_walk_youthful_001.bvh")


def median_ms(fn, repeats, warmup=10):
    for _ in range(warmup):
        fn()
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return 1000.0 * float(np.median(times))


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__)
    ap.add_argument("--model-dir", default=None)
    ap.add_argument("--bvh", default=DEFAULT_BVH)
    ap.add_argument("--repeats", type=int, default=200)
    ap.add_argument("--batch", type=int, default=32)
    ap.add_argument("--json")
    args = ap.parse_args(argv)
    motion = read_bvh(args.bvh)
    world = canonical_positions(motion)                      # Y up, cm
    yup = world_to_yup_mm(resample(world, motion.fps, 25.0, end_aligned=False))
    print(f"onnxruntime {onnxruntime_version()}, action {os.path.basename(args.bvh)}: "
          f"{len(world)} frames at {motion.fps:g} fps, {os.cpu_count()} CPUs")
    results = []
    for threads in (1, 2):
        pred = Predictor(args.model_dir, threads=threads)
        for model in pred.sessions:
            period = 28.0
            shift = pred.shift_for(model, period)
            need = pred.frames_needed(model, period)
            hist = yup[None, :need]
            bones = canonical_bones(pred.config, model)          # body-invariant models
            x, _ = model_inputs(hist, pred.n_input, shift, canonical_bones=bones)
            graph = median_ms(lambda: pred.run(model, x), args.repeats)
            single = median_ms(lambda: pred.run(model, model_inputs(
                hist, pred.n_input, shift, canonical_bones=bones)[0]), args.repeats)
            roll = median_ms(lambda: pred.rollout_yup(model, hist, 25, shift), args.repeats // 2)
            bake_runs = []
            for _ in range(4):                   # first run warms up the allocator
                t = time.perf_counter()
                at, out = pred.predict_action(world, motion.fps, model,
                                              period=period * motion.fps / 25.0,
                                              up_axis=1, unit_to_mm=10.0, batch=args.batch)
                bake_runs.append(time.perf_counter() - t)
            bake = float(np.median(bake_runs[1:]))
            row = {"model": model, "threads": threads, "predict_10_graph_ms": round(graph, 3),
                   "predict_10_ms": round(single, 3), "rollout_25_ms": round(roll, 3),
                   "bake_predictions": int(len(at)), "bake_seconds": round(bake, 3),
                   "bake_rollouts_per_s": round(len(at) / bake, 1),
                   "bake_graph_passes_per_s": round(3 * len(at) / bake, 1)}
            results.append(row)
            print(f"{model:8s} threads={threads}: one 10-frame prediction {graph:.2f} ms graph, "
                  f"{single:.2f} ms with inputs; 25-frame rollout {roll:.2f} ms; whole action "
                  f"{len(at)} rollouts in {bake:.2f} s = {len(at) / bake:.0f} predictions/s "
                  f"({3 * len(at) / bake:.0f} graph passes/s, batch {args.batch})", flush=True)
    if args.json:
        with open(args.json, "w", encoding="utf-8") as fh:
            json.dump({"onnxruntime": onnxruntime_version(), "results": results}, fh, indent=1)
    return results


if __name__ == "__main__":
    main()
