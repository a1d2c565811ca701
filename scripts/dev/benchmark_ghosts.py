"""Speed of the previews: milliseconds per ghost update (cached and uncached) and seconds per
comparison-grid cell.

    python scripts/dev/benchmark_ghosts.py [INPUT.bvh|.blend] [--frames 60] [--threads 1]
        [--model-dir DIR] [--no-grid]
    blender --background --python scripts/dev/benchmark_ghosts.py -- [same]

A ghost update is what the ``frame_change_post`` handler does on every frame change: look up
(or predict) both models' futures, sample the real future, assemble the stick figures and
copy them into the ghost meshes. It is timed on its own and as part of ``scene.frame_set``
(which also evaluates the armature; the difference to ``frame_set`` without ghosts is the
cost the ghosts add). "Uncached" predicts both models on the fly at every frame; "cached"
reads predictions baked beforehand (the bake's throughput is printed too).
"""
import argparse
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))  # scripts/
import _bpy_env  # noqa: E402
import _package  # noqa: E402

DEFAULT_INPUT = os.path.join(os.path.dirname(_bpy_env.ROOT), "shared", "data", "mocap",
                             "bandai_namco", "dataset-1_walk_normal_001.bvh")


def _median_ms(times):
    times = sorted(times)
    return 1000.0 * times[len(times) // 2], 1000.0 * times[int(0.9 * (len(times) - 1))]


def main(argv=None):
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("input", nargs="?", default=DEFAULT_INPUT)
    parser.add_argument("--frames", type=int, default=60, help="frame changes timed per case")
    parser.add_argument("--threads", type=int, default=1, help="onnxruntime intra-op threads")
    parser.add_argument("--model-dir", default="",
                        help="models trained by scripts/training (default: the shipped ones)")
    parser.add_argument("--no-grid", action="store_true", help="skip the grid timing")
    args = parser.parse_args(_bpy_env.script_args() if argv is None else argv)
    bpy = _bpy_env.start_bpy()
    pkg, where = _package.deftnet()
    ghosts = _package.submodule(pkg, "blender.ghosts")
    own = [] if hasattr(bpy.types.Scene, "deftnet") else \
        [_package.submodule(pkg, "blender.properties"), ghosts]       # settings and handlers
    for module in own:
        module.register()
    render = _package.submodule(pkg, "blender.render")
    print(f"benchmark_ghosts: using {where}; input {args.input}")
    exchange = _package.submodule(pkg, "blender.exchange")
    exchange.open_input(args.input)
    obj = exchange.animated_armatures()[0]
    scene = bpy.context.scene
    predict = _package.submodule(pkg, "core.predict")
    predictor = predict.Predictor(args.model_dir or None, threads=args.threads)
    ghosts.set_predictor(predictor)
    ghosts.show(scene, obj)
    data = ghosts.readout(scene)["data"]
    start = data.first + max(data.need.values())
    frames = list(range(start, min(start + args.frames, data.first + len(data.positions))))
    if len(frames) < 2:
        raise SystemExit(f"benchmark_ghosts: error: {args.input} is too short: both models need "
                         f"{max(data.need.values()) + 1} frames of history, it has "
                         f"{len(data.positions)}")
    print(f"  action: {len(data.positions)} frames at {data.fps:g} fps; ghosts: "
          f"{len(ghosts.ghost_objects(scene))} objects ({', '.join(ghosts.rows(scene.deftnet.ghosts))}); "
          f"onnxruntime {getattr(predictor, 'ort_version', '?')}, {args.threads} thread(s)")

    def time_updates(reset):
        handler, total = [], []
        for f in frames:
            reset()
            scene.frame_current = f
            t = time.perf_counter()
            ghosts.update(scene)
            handler.append(time.perf_counter() - t)
        for f in frames:
            reset()
            t = time.perf_counter()
            scene.frame_set(f)
            total.append(time.perf_counter() - t)
        return _median_ms(handler), _median_ms(total)

    def forget():
        for arr in data.baked.values():
            arr[:] = float("nan")

    # frame_set without ghosts: Blender's own cost of evaluating the armature
    scene.deftnet.ghosts.enabled = False
    base = []
    for f in frames:
        t = time.perf_counter()
        scene.frame_set(f)
        base.append(time.perf_counter() - t)
    scene.deftnet.ghosts.enabled = True
    base_ms = _median_ms(base)
    (h_unc, t_unc) = time_updates(forget)
    t = time.perf_counter()
    n = ghosts.bake(scene)
    bake_s = time.perf_counter() - t
    (h_c, t_c) = time_updates(lambda: None)
    print(f"  frame_set without ghosts:       median {base_ms[0]:7.2f} ms (p90 {base_ms[1]:.2f})")
    print(f"  ghost update, uncached:         median {h_unc[0]:7.2f} ms (p90 {h_unc[1]:.2f});"
          f"  frame_set with it {t_unc[0]:.2f} ms")
    print(f"  bake: {n} predictions in {bake_s:.2f} s ({n / max(bake_s, 1e-9):.0f} per second, "
          f"both models)")
    print(f"  ghost update, cached:           median {h_c[0]:7.2f} ms (p90 {h_c[1]:.2f});"
          f"  frame_set with it {t_c[0]:.2f} ms")
    if not args.no_grid:
        import tempfile
        out = os.path.join(tempfile.mkdtemp(prefix="deftnet_grid_"), "grid.png")
        action = obj.animation_data.action
        render.render_grid(obj, action, out, rows="original")      # warm up EGL/Workbench
        for rows in ("original,retimed", "ground_truth,histrep,deftnet"):
            t = time.perf_counter()
            res = render.render_grid(obj, action, out, rows=rows)
            s = time.perf_counter() - t
            cells = len(res.rows) * len(res.frames)
            print(f"  grid {rows}: {cells} cells, {res.size[0]}x{res.size[1]} px, {s:.2f} s "
                  f"= {s / cells:.3f} s per cell")
    ghosts.clear(scene)
    ghosts.set_predictor(None)
    for module in reversed(own):
        module.unregister()
    return 0


if __name__ == "__main__":
    try:
        sys.exit(main())
    except Exception as err:                            # noqa: BLE001 (ForecastError, GridError, ...)
        print(f"benchmark_ghosts: error: {err}", file=sys.stderr)
        sys.exit(1)
