"""Render a comparison grid of stick figures (rows: motions or methods, columns: frames).

    blender --background --python scripts/render_grid.py -- INPUT --output FILE.png [options]
    python scripts/render_grid.py INPUT --output FILE.png [options]            (bpy wheel)
    python scripts/render_grid.py INPUT... --output-dir DIR [--ray [ADDRESS]] [options]

INPUT is a .blend (its first animated armature, or ``--armature NAME``), or a .bvh, .fbx,
.glb or .gltf (imported with Blender's own importer). Rows (``--rows``, comma-separated): ``original``, ``retimed``
(the action re-timed to its median contact cycle: the paper's Figure 2), ``ground_truth``,
``histrep``, ``deftnet`` (each model's 1-second forecast from the history that ends at
``--start``). Default rows: ``original,retimed``. Columns are ``--frames`` (``10,20,30`` or
``10-60:10``); by default two cycles in quarter-cycle steps for original/retimed, and
0.04-1 s after ``--start`` for forecasts. Every cell has the same orthographic side view,
a floor line, a row label and a frame number; a red marker under the right foot flags the
cell nearest to each right-foot contact (action markers, else detected). Workbench, one PNG.

``--mapping FILE.json`` (a rig mapping preset) gives the canonical joints' bones; by default
the armature's mapping table, else the joints found from the rig's structure.
``--layout FILE.json`` also writes ``{"size": [w, h], "rows", "frames", "start",
"cells": [{"row", "col", "box": [x0, y0, x1, y1]}]}`` (pixels, top-left origin).
Several inputs with ``--output-dir DIR`` render DIR/<input stem>.png each (one line per
grid; ``--ray`` renders them as Ray tasks, see ``batch_retime.py``). Exit status: 0 on
success, 1 when a grid cannot be made (the message says why), 2 on bad
usage; every error is one line on stderr. The input file is never saved (and a .blend input
is opened with its scripts disabled); the PNG and the layout are written under temporary
names, checked (the PNG is decoded) and renamed, so a failed write never leaves a broken file.
"""
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _bpy_env  # noqa: E402
import _package  # noqa: E402
import _cli  # noqa: E402
import _cluster  # noqa: E402  (imports no Ray until --ray is used)

PROG = "render_grid.py"
ROWS = ("original", "retimed", "ground_truth", "histrep", "deftnet")
#: Every task opens its input as the current file first (:mod:`_cluster` skips its reset).
TASK_OPENS_FILE = True


def parse_args(argv):
    parser = _cli.Parser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("inputs", nargs="+", metavar="INPUT",
                        help=".blend, .bvh, .fbx, .glb or .gltf file(s)")
    where = parser.add_mutually_exclusive_group(required=True)
    where.add_argument("--output", help="PNG file to write (one input)")
    where.add_argument("--output-dir", metavar="DIR",
                       help="folder for DIR/<input stem>.png (any number of inputs)")
    parser.add_argument("--rows", default="original,retimed",
                        help="comma-separated rows from " + ", ".join(ROWS))
    parser.add_argument("--frames", default="", help="column frames: 10,20,30 or 10-60:10")
    parser.add_argument("--start", type=int, default=None,
                        help="last observed frame of the forecasts (histrep/deftnet rows)")
    parser.add_argument("--armature", default="", help="armature to use in a .blend")
    parser.add_argument("--layout", default="", help="also write the cell layout as JSON")
    parser.add_argument("--mapping", default="", help="rig mapping preset (JSON)")
    _cluster.add_options(parser)
    args = parser.parse_args(argv)
    _cluster.check_options(parser, args)
    bad = [r for r in args.rows.split(",") if r.strip() and r.strip() not in ROWS]
    if bad or not args.rows.strip():
        parser.error(f"unknown row(s) {', '.join(bad) or '(none)'}; use {', '.join(ROWS)}")
    if args.output and len(args.inputs) > 1:
        parser.error("--output names one PNG; use --output-dir for several inputs")
    if args.layout and not args.output:
        parser.error("--layout goes with --output (one input)")
    return args


def jobs_of(args):
    """[(input, output PNG, layout or "")]: one per input."""
    if args.output:
        return [(args.inputs[0], args.output, args.layout)]
    return [(path, os.path.join(args.output_dir,
                                os.path.splitext(os.path.basename(path))[0] + ".png"), "")
            for path in args.inputs]


def path_conflict(args, jobs):
    """Why the output paths cannot be used (one line), or None."""
    if args.output_dir and not os.path.isdir(args.output_dir):
        return f"--output-dir is not a folder: {args.output_dir}"
    inputs = [job[0] for job in jobs]
    seen = {}
    for path, output, layout in jobs:
        if not output.lower().endswith(".png"):
            return f"--output must be a .png file, got {output}"
        if output in seen:
            return f"{seen[output]} and {path} would both be written to {output}"
        seen[output] = path
        for flag, target in (("--output", output), ("--layout", layout)):
            if target and any(_cli.same_file(target, p) for p in inputs):
                return f"{flag} {target} would overwrite the input"
            folder = os.path.dirname(os.path.abspath(target)) if target else None
            if folder and not os.path.isdir(folder):
                return f"the folder of {flag} does not exist: {folder}"
            if target and os.path.isdir(target):
                return f"{flag} is a folder: {target}"
        if layout and _cli.same_file(layout, output):
            return "--layout and --output name the same file"
    return None


def layout_json(result):
    """The cell layout of a rendered grid as JSON text."""
    return json.dumps({"size": list(result.size), "rows": result.rows, "frames": result.frames,
                       "start": result.start,
                       "cells": [{"row": r, "col": c, "box": list(box)}
                                 for (r, c), box in sorted(result.cells.items())]}, indent=1)


def worker_state(args):
    """bpy booted and the add-on modules a grid needs (once per process, :mod:`_cluster`)."""
    _bpy_env.start_bpy()
    pkg, where = _package.deftnet()
    mod = lambda name: _package.submodule(pkg, name)
    return {"args": args, "where": where, "render": mod("blender.render"),
            "output_files": mod("core.output_files"), "exchange": mod("blender.exchange"),
            "presets": mod("core.rig_presets"), "errors": _package.user_errors(pkg)}


def run_task(state, job):
    """Render one grid; ``(ok, line)``: the summary, or the one-line error. Never raises a
    user error (the serial loop and the Ray tasks both use this)."""
    args, render, presets = state["args"], state["render"], state["presets"]
    path, output, layout = job
    try:
        render.check_output(os.path.abspath(output))
        state["exchange"].open_input(path)
        obj = state["exchange"].animated_armatures(args.armature)[0]
        mapping = presets.fit_preset(presets.load_preset(args.mapping)[1],
                                     obj.data.bones.keys()) if args.mapping else None
        t = time.perf_counter()
        result = render.render_grid(obj, obj.animation_data.action, output, rows=args.rows,
                                    frames=args.frames, start=args.start, mapping=mapping)
        total = time.perf_counter() - t
        if layout:
            state["output_files"].write_text(layout, layout_json(result))
    except state["errors"] as err:
        return False, _cli.one_line(err)
    cells = len(result.rows) * len(result.frames)
    return True, (f"{result.path}: {len(result.rows)} rows x {len(result.frames)} frames "
                  f"({', '.join(result.rows)}; frames {', '.join(map(str, result.frames))}), "
                  f"{total:.2f} s ({total / cells:.3f} s per cell)")


def main(argv=None):
    args = parse_args(_bpy_env.script_args() if argv is None else argv)
    jobs = jobs_of(args)
    problem = path_conflict(args, jobs)
    if problem:
        return _cli.usage_error(PROG, problem)
    failed = []

    def finished(n, result):
        if isinstance(result, _cluster.LostTask):
            result = (False, str(result))
        ok, line = result
        name = "" if len(jobs) == 1 else f"{os.path.basename(jobs[n][0])}: "
        if ok:
            print(f"render_grid: {line}", flush=True)
        else:
            failed.append(n)
            print(f"{PROG}: error: {name}{line}", file=sys.stderr, flush=True)

    if args.ray is None:
        state = worker_state(args)
        print(f"render_grid: using {state['where']}", flush=True)
        for n, job in enumerate(jobs):
            finished(n, run_task(state, job))
    else:
        try:
            _cluster.import_ray()
            print("render_grid: using a Ray cluster", flush=True)
            _cluster.run(args, "render_grid", args, jobs, finished)
        except _cluster.ClusterError as err:
            return _cli.usage_error(PROG, err)
        except _cluster.Interrupted as err:
            return _cluster.interrupted(PROG, err)
    return 1 if failed else 0


if __name__ == "__main__":
    _cli.leave(main())
