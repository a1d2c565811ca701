"""Render a comparison grid of stick figures (rows: motions or methods, columns: frames).

    blender --background --python scripts/render_grid.py -- INPUT --output FILE.png [options]
    python scripts/render_grid.py INPUT --output FILE.png [options]            (bpy wheel)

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
Exit status: 0 on success, 1 when the grid cannot be made (the message says why), 2 on bad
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

PROG = "render_grid.py"
ROWS = ("original", "retimed", "ground_truth", "histrep", "deftnet")


def parse_args(argv):
    parser = _cli.Parser(prog=PROG, description=__doc__.splitlines()[0])
    parser.add_argument("input", help=".blend, .bvh, .fbx, .glb or .gltf file")
    parser.add_argument("--output", required=True, help="PNG file to write")
    parser.add_argument("--rows", default="original,retimed",
                        help="comma-separated rows from " + ", ".join(ROWS))
    parser.add_argument("--frames", default="", help="column frames: 10,20,30 or 10-60:10")
    parser.add_argument("--start", type=int, default=None,
                        help="last observed frame of the forecasts (histrep/deftnet rows)")
    parser.add_argument("--armature", default="", help="armature to use in a .blend")
    parser.add_argument("--layout", default="", help="also write the cell layout as JSON")
    parser.add_argument("--mapping", default="", help="rig mapping preset (JSON)")
    args = parser.parse_args(argv)
    bad = [r for r in args.rows.split(",") if r.strip() and r.strip() not in ROWS]
    if bad or not args.rows.strip():
        parser.error(f"unknown row(s) {', '.join(bad) or '(none)'}; use {', '.join(ROWS)}")
    return args


def path_conflict(args):
    """Why the output paths cannot be used (one line), or None."""
    if not args.output.lower().endswith(".png"):
        return f"--output must be a .png file, got {args.output}"
    for flag, path in (("--output", args.output), ("--layout", args.layout)):
        if path and _cli.same_file(path, args.input):
            return f"{flag} {path} would overwrite the input"
        folder = os.path.dirname(os.path.abspath(path)) if path else None
        if folder and not os.path.isdir(folder):
            return f"the folder of {flag} does not exist: {folder}"
        if path and os.path.isdir(path):
            return f"{flag} is a folder: {path}"
    if args.layout and _cli.same_file(args.layout, args.output):
        return "--layout and --output name the same file"
    return None


def layout_json(result):
    """The cell layout of a rendered grid as JSON text."""
    return json.dumps({"size": list(result.size), "rows": result.rows, "frames": result.frames,
                       "start": result.start,
                       "cells": [{"row": r, "col": c, "box": list(box)}
                                 for (r, c), box in sorted(result.cells.items())]}, indent=1)


def main(argv=None):
    args = parse_args(_bpy_env.script_args() if argv is None else argv)
    problem = path_conflict(args)
    if problem:
        return _cli.usage_error(PROG, problem)
    _bpy_env.start_bpy()
    pkg, where = _package.deftnet()
    render = _package.submodule(pkg, "blender.render")
    output_files = _package.submodule(pkg, "core.output_files")
    exchange = _package.submodule(pkg, "blender.exchange")
    presets = _package.submodule(pkg, "core.rig_presets")
    print(f"render_grid: using {where}", flush=True)
    try:
        render.check_output(os.path.abspath(args.output))
        exchange.open_input(args.input)
        obj = exchange.animated_armatures(args.armature)[0]
        mapping = presets.fit_preset(presets.load_preset(args.mapping)[1],
                                     obj.data.bones.keys()) if args.mapping else None
        t = time.perf_counter()
        result = render.render_grid(obj, obj.animation_data.action, args.output, rows=args.rows,
                                    frames=args.frames, start=args.start, mapping=mapping)
        total = time.perf_counter() - t
        if args.layout:
            output_files.write_text(args.layout, layout_json(result))
    except _package.user_errors(pkg) as err:
        return _cli.fail(PROG, err)
    cells = len(result.rows) * len(result.frames)
    print(f"render_grid: {result.path}: {len(result.rows)} rows x {len(result.frames)} frames "
          f"({', '.join(result.rows)}; frames {', '.join(map(str, result.frames))}), "
          f"{total:.2f} s ({total / cells:.3f} s per cell)", flush=True)
    return 0


if __name__ == "__main__":
    _cli.leave(main())
