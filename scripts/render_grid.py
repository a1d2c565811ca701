"""Render a comparison grid of stick figures (rows: motions or methods, columns: frames).

    blender --background --python scripts/render_grid.py -- INPUT --output FILE.png [options]
    python scripts/render_grid.py INPUT --output FILE.png [options]            (bpy wheel)

INPUT is a .blend (its first animated armature, or ``--armature NAME``) or a .bvh (imported
with Blender's own importer). Rows (``--rows``, comma-separated): ``original``, ``retimed``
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
usage. The input file is never saved.
"""
import argparse
import json
import os
import sys
import time

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _bpy_env  # noqa: E402

ROWS = ("original", "retimed", "ground_truth", "histrep", "deftnet")


def parse_args(argv):
    parser = argparse.ArgumentParser(prog="render_grid.py", description=__doc__.splitlines()[0])
    parser.add_argument("input", help=".blend or .bvh file")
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


def main(argv=None):
    args = parse_args(_bpy_env.script_args() if argv is None else argv)
    _bpy_env.start_bpy()
    pkg, where = _bpy_env.deftnet()
    render = _bpy_env.submodule(pkg, "blender.render")
    presets = _bpy_env.submodule(pkg, "core.rig_presets")
    errors = (_bpy_env.InputError, render.GridError, _bpy_env.submodule(pkg, "core.skeleton").MappingError,
              _bpy_env.submodule(pkg, "blender.anim_io").AnimIOError,
              _bpy_env.submodule(pkg, "blender.ghosts").GhostError)
    print(f"render_grid: using {where}", flush=True)
    try:
        render.check_output(os.path.abspath(args.output))
        _bpy_env.load_input(args.input)
        obj = _bpy_env.animated_armatures(args.armature)[0]
        mapping = presets.fit_preset(presets.load_preset(args.mapping)[1],
                                     obj.data.bones.keys()) if args.mapping else None
        t = time.perf_counter()
        result = render.render_grid(obj, obj.animation_data.action, args.output, rows=args.rows,
                                    frames=args.frames, start=args.start, mapping=mapping)
        total = time.perf_counter() - t
    except errors as err:
        print(f"render_grid: error: {err}", file=sys.stderr, flush=True)
        return 1
    cells = len(result.rows) * len(result.frames)
    print(f"render_grid: {result.path}: {len(result.rows)} rows x {len(result.frames)} frames "
          f"({', '.join(result.rows)}; frames {', '.join(map(str, result.frames))}), "
          f"{total:.2f} s ({total / cells:.3f} s per cell)", flush=True)
    if args.layout:
        with open(args.layout, "w", encoding="utf-8") as fh:
            json.dump({"size": list(result.size), "rows": result.rows, "frames": result.frames,
                       "start": result.start,
                       "cells": [{"row": r, "col": c, "box": list(box)}
                                 for (r, c), box in sorted(result.cells.items())]}, fh, indent=1)
    return 0


if __name__ == "__main__":
    sys.exit(main())
