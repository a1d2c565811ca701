"""Retime walks and dances in batch: every contact-to-contact cycle to one period.

    blender --background --python scripts/batch_retime.py -- INPUT... --output-dir DIR [options]
    python scripts/batch_retime.py INPUT... --output-dir DIR [options]      (bpy wheel)

INPUT is a .blend (each of its animated armatures), a .bvh (imported with Blender's own BVH
importer, scene frame rate taken from the file) or a folder (its .bvh and .blend files, in
name order). For every input, DIR/<input stem>.blend is written holding the source action
untouched (kept with a fake user) and the new periodic action ``<source>.periodic``
(assigned to the armature, with contact markers at start + k*P and a frame range).

Contacts (right-foot heel strikes, in source frames): ``--contacts F1,F2,...`` uses those
frames; ``--detect`` detects them from the foot's trajectory; with neither, the contact
markers already on a .blend action are used, and detection runs when there are none. The
source action's markers are never changed.

Period: ``--period FRAMES`` (may be fractional), ``--bpm BPM [--beats-per-cycle N]`` at the
input's frame rate, else the median source cycle.

The add-on code used is the *installed* DeFT-Net extension when one is enabled in this
Blender, otherwise ``deftnet_addon`` from this repository (the first console line says which).
Started from Python, ``BLENDER_USER_RESOURCES`` is pointed at a temporary folder first
(unless already set), so the run never touches ``~/.config/blender``.

Console: one line per input, e.g. ``[3/20] walk.bvh ... ok (6 cycles, P=33)``.
Report (``--report FILE.json``): ``{"results": [{"input", "ok", "error", "armature",
"source_action", "action", "fps", "contacts", "cycle_lengths", "period", "frames",
"output"}, ...]}``, one entry per armature (one per input when it fails before an armature
is found); ``contacts`` are source frames, ``frames`` is the new action's [first, last] frame.
Exit status: 0 when every input succeeded, 1 when any failed (the others are still done),
2 on bad usage (one line on stderr).

Nothing is lost: the run refuses (exit 2) when an output or the report would replace an
input, when two inputs would write one output, and when an output or the report already
exists (unless ``--overwrite``). Every .blend is saved under a temporary name in the output
folder, read back and only then renamed (a full disk is a failure, never a broken file
reported ok); .blend inputs are opened with their scripts disabled.
"""
import argparse
import json
import os
import sys
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _bpy_env  # noqa: E402
import _cli  # noqa: E402

PROG = "batch_retime.py"
INPUT_EXTENSIONS = (".blend", ".bvh")


InputError = _bpy_env.InputError


def _frames_list(text):
    try:
        frames = [int(round(_cli.finite_float(x))) for x in text.split(",") if x.strip()]
    except argparse.ArgumentTypeError:
        raise argparse.ArgumentTypeError(f"expected frame numbers F1,F2,..., got {text!r}")
    if not frames:
        raise argparse.ArgumentTypeError("no contact frames given")
    return frames


def parse_args(argv):
    parser = _cli.Parser(
        prog=PROG,
        description="Retime walks/dances so every right-foot contact cycle lasts one period.")
    parser.add_argument("inputs", nargs="+", metavar="INPUT",
                        help=".blend or .bvh files, or folders holding them")
    parser.add_argument("--output-dir", required=True, metavar="DIR",
                        help="folder for the <input stem>.blend results")
    contacts = parser.add_mutually_exclusive_group()
    contacts.add_argument("--detect", action="store_true",
                          help="detect contacts (default: use existing markers, else detect)")
    contacts.add_argument("--contacts", type=_frames_list, metavar="F1,F2,...",
                          help="contact frames in source frames")
    period = parser.add_mutually_exclusive_group()
    period.add_argument("--period", type=_cli.finite_float, metavar="FRAMES",
                        help="frames per cycle (default: the median source cycle)")
    period.add_argument("--bpm", type=_cli.finite_float, metavar="BPM", help="music tempo")
    parser.add_argument("--beats-per-cycle", type=_cli.finite_float, default=None, metavar="N",
                        help="beats per right-to-right cycle with --bpm (default 2)")
    parser.add_argument("--armature", metavar="NAME", help="only this armature")
    parser.add_argument("--foot", metavar="BONE", default="",
                        help="right foot bone (default: found by name)")
    parser.add_argument("--report", metavar="FILE.json", help="write the JSON report here")
    parser.add_argument("--in-place", action="store_true", help="remove the root's progress")
    parser.add_argument("--loop", action="store_true", help="make the result loop seamlessly")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace outputs (and the report) that already exist")
    args = parser.parse_args(argv)
    if args.beats_per_cycle is not None and args.bpm is None:
        parser.error("--beats-per-cycle needs --bpm")
    if args.beats_per_cycle is None:
        args.beats_per_cycle = 2.0
    return args


def output_path(output_dir, path):
    """The .blend an input is retimed into."""
    return os.path.join(output_dir, os.path.splitext(os.path.basename(path))[0] + ".blend")


def path_conflict(args, inputs):
    """Why the run would lose or overwrite a file (one line), or None when it is safe."""
    out_dir = args.output_dir
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        return f"--output-dir is a file, not a folder: {out_dir}"
    files = [p for p, problem in inputs if problem is None]
    outputs = {}
    for path in files:
        out = output_path(out_dir, path)
        if _cli.same_file(out, path):
            return f"the output {out} would overwrite its input; choose another --output-dir"
        if out in outputs:
            return (f"{outputs[out]} and {path} would both be written to {out}; "
                    "retime them into different --output-dir folders")
        if os.path.exists(out) and not args.overwrite:
            return f"{out} already exists; pass --overwrite to replace it"
        outputs[out] = path
    if args.report:
        if os.path.isdir(args.report):
            return f"--report is a folder: {args.report}"
        if any(_cli.same_file(args.report, p) for p in files + list(outputs)):
            return f"--report {args.report} would overwrite an input or an output"
        if os.path.exists(args.report) and not args.overwrite:
            return f"the report {args.report} already exists; pass --overwrite to replace it"
    return None


def prepare_folders(args):
    """Create the output (and report) folders; a one-line reason when they cannot be used."""
    folders = [args.output_dir] + ([os.path.dirname(os.path.abspath(args.report))]
                                   if args.report else [])
    for folder in folders:
        try:
            os.makedirs(folder, exist_ok=True)
        except OSError as exc:
            return f"cannot create the folder {folder}: {exc.strerror or exc}"
        if not os.access(folder, os.W_OK | os.X_OK):
            return f"the folder {folder} is not writable"
    return None


def expand_inputs(inputs):
    """[(path, problem-or-None)]: folders expanded to their .bvh/.blend files."""
    out = []
    for path in inputs:
        if os.path.isdir(path):
            files = sorted(os.path.join(path, f) for f in os.listdir(path)
                           if f.lower().endswith(INPUT_EXTENSIONS)
                           and os.path.isfile(os.path.join(path, f)))
            if not files:
                out.append((path, "folder holds no .bvh or .blend files"))
            out.extend((f, None) for f in files)
        else:
            out.append((path, None))
    return out


class Batch:
    """The add-on functions and the per-input work."""

    def __init__(self, args):
        self.args = args
        self.bpy = _bpy_env.start_bpy()
        self.pkg, self.where = _bpy_env.deftnet()
        mod = lambda name: _bpy_env.submodule(self.pkg, name)
        self.anim_io = mod("blender.anim_io")
        self.files = mod("blender.files")
        self.markers = mod("blender.markers")
        self.pipeline = mod("blender.pipeline")
        self.output_files = mod("core.output_files")
        self.user_errors = _bpy_env.user_errors(self.pkg)

    # ---- one armature ---------------------------------------------------------------
    def contacts_for(self, obj, action):
        args = self.args
        if args.contacts is not None:
            return list(args.contacts), "given"
        if not args.detect:
            existing = self.markers.get_contacts(action)
            if len(existing):
                return [int(f) for f in existing], "markers"
        found = self.pipeline.detect(obj, action, args.foot)
        return [int(f) for f in found], "detected"

    def retime_armature(self, obj, entry):
        args = self.args
        action = obj.animation_data.action
        entry.update(armature=obj.name, source_action=action.name,
                     fps=self.anim_io.scene_fps(self.bpy.context.scene))
        contacts, _how = self.contacts_for(obj, action)
        entry["contacts"] = contacts
        if args.bpm is not None:
            mode, kw = "BPM", dict(bpm=args.bpm, beats_per_cycle=args.beats_per_cycle)
        elif args.period is not None:
            mode, kw = "FRAMES", dict(period=args.period)
        else:
            mode, kw = "MEDIAN", {}
        new_action, slot, result = self.pipeline.retime(
            obj, action, mode, in_place=args.in_place, loop=args.loop, contacts=contacts, **kw)
        if action.library is None:
            action.use_fake_user = True        # keep the source in the saved file
        self.pipeline.show_result(obj, self.bpy.context.scene, new_action, slot, result, args.loop)
        entry.update(action=new_action.name, cycle_lengths=[float(x) for x in result.cycle_lengths],
                     period=float(result.period),
                     frames=[int(result.motion.frames[0]), int(result.motion.frames[-1])])
        return len(contacts) - 1, result.period

    def run_input(self, path):
        """Entries for one input file (raises InputError before any armature is found)."""
        _bpy_env.load_input(path)
        entries, summary = [], []
        for obj in _bpy_env.animated_armatures(self.args.armature):
            entry = _entry(path)
            try:
                cycles, period = self.retime_armature(obj, entry)
                entry["ok"] = True
                summary.append(f"{cycles} cycles, P={period:g}")
            except self.user_errors as err:
                entry["error"] = _cli.one_line(err)
            entries.append(entry)
        done = [e for e in entries if e["ok"]]
        if done:
            out = output_path(self.args.output_dir, path)
            try:
                self.files.save_blend_copy(
                    out, [e["source_action"] for e in done] + [e["action"] for e in done])
            except self.output_files.OutputError as err:
                for e in done:
                    e.update(ok=False, error=str(err))
                summary = []
            for e in entries:
                if e["ok"]:
                    e["output"] = out
        return entries, summary

    def write_report(self, path, results):
        """Write the JSON report atomically and read it back."""
        temporary = self.output_files.temporary_path(path)
        text = json.dumps({"results": results}, indent=2) + "\n"
        try:
            with open(temporary, "w", encoding="utf-8") as fh:
                fh.write(text)
            with open(temporary, encoding="utf-8") as fh:
                complete = fh.read() == text
        except OSError as exc:
            self.output_files.discard(temporary)
            raise self.output_files.OutputError(
                f"cannot write the report {path}: {exc.strerror or exc}") from None
        if not complete:
            self.output_files.discard(temporary)
            raise self.output_files.OutputError(f"the report {path} did not write completely")
        self.output_files.commit(temporary, path)


def _entry(path):
    return {"input": path, "ok": False, "error": None, "armature": None, "source_action": None,
            "action": None, "fps": None, "contacts": None, "cycle_lengths": None,
            "period": None, "frames": None, "output": None}


def main(argv=None):
    args = parse_args(_bpy_env.script_args() if argv is None else argv)
    try:
        sys.stdout.reconfigure(line_buffering=True)      # keep our lines in order with Blender's
    except (AttributeError, ValueError):
        pass
    inputs = expand_inputs(args.inputs)
    problem = path_conflict(args, inputs) or prepare_folders(args)
    if problem:
        return _cli.usage_error(PROG, problem)
    batch = Batch(args)
    print(f"deftnet batch_retime: using the {batch.where}", flush=True)
    results = []
    for n, (path, problem) in enumerate(inputs, start=1):
        label = f"[{n}/{len(inputs)}] {os.path.basename(os.path.normpath(path)) or path}"
        try:
            if problem:
                raise InputError(problem)
            entries, summary = batch.run_input(path)
        except batch.user_errors as err:
            entries, summary = [dict(_entry(path), error=_cli.one_line(err))], []
        except Exception as err:                      # keep going; say what broke
            traceback.print_exc()
            entries, summary = [dict(_entry(path), error=f"{type(err).__name__}: {err}")], []
        results.extend(entries)
        failed = [e for e in entries if not e["ok"]]
        if not failed:
            print(f"{label} ... ok ({'; '.join(summary)})", flush=True)
        else:
            msgs = "; ".join((f"{e['armature']}: " if e["armature"] and len(entries) > 1 else "")
                             + e["error"] for e in failed)
            done = f" ({'; '.join(summary)} done)" if summary else ""
            print(f"{label} ... FAILED: {msgs}{done}", flush=True)
    if args.report:
        try:
            batch.write_report(args.report, results)
        except batch.output_files.OutputError as err:
            return _cli.fail(PROG, err)
    ok = sum(e["ok"] for e in results)
    print(f"deftnet batch_retime: {ok} of {len(results)} retimed", flush=True)
    return 0 if results and all(e["ok"] for e in results) else 1


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.exit(code)
