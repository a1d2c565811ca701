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
"output", "contact_confidence", "left_contacts", "left_contact_confidence"}, ...]}``, one
entry per armature (one per input when it fails before an armature is found); ``contacts``
are source frames, ``frames`` is the new action's [first, last] frame. ``left_contacts``
are the left foot's (markers on the action, else detected; reported, never used for
retiming); a ``*_confidence`` list holds one value in [0, 1] per contact, null for a contact
that was given or marked by hand.
Exit status: 0 when every input succeeded, 1 when any failed (the others are still done),
2 on bad usage.
"""
import argparse
import json
import os
import sys
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _bpy_env  # noqa: E402

INPUT_EXTENSIONS = (".blend", ".bvh")


InputError = _bpy_env.InputError


def _frames_list(text):
    try:
        frames = [int(round(float(x))) for x in text.split(",") if x.strip()]
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected frame numbers F1,F2,..., got {text!r}")
    if not frames:
        raise argparse.ArgumentTypeError("no contact frames given")
    return frames


def parse_args(argv):
    parser = argparse.ArgumentParser(
        prog="batch_retime.py",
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
    period.add_argument("--period", type=float, metavar="FRAMES",
                        help="frames per cycle (default: the median source cycle)")
    period.add_argument("--bpm", type=float, metavar="BPM", help="music tempo")
    parser.add_argument("--beats-per-cycle", type=float, default=None, metavar="N",
                        help="beats per right-to-right cycle with --bpm (default 2)")
    parser.add_argument("--armature", metavar="NAME", help="only this armature")
    parser.add_argument("--foot", metavar="BONE", default="",
                        help="right foot bone (default: found by name)")
    parser.add_argument("--report", metavar="FILE.json", help="write the JSON report here")
    parser.add_argument("--in-place", action="store_true", help="remove the root's progress")
    parser.add_argument("--loop", action="store_true", help="make the result loop seamlessly")
    args = parser.parse_args(argv)
    if args.beats_per_cycle is not None and args.bpm is None:
        parser.error("--beats-per-cycle needs --bpm")
    if args.beats_per_cycle is None:
        args.beats_per_cycle = 2.0
    return args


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
        self.markers = mod("blender.markers")
        self.pipeline = mod("blender.pipeline")
        self.contacts_core = mod("core.contacts")
        self.retime_core = mod("core.retime")
        self.skeleton = mod("core.skeleton")
        self.user_errors = (InputError, self.anim_io.AnimIOError, self.contacts_core.ContactError,
                            self.retime_core.RetimeError, self.skeleton.MappingError)

    # ---- one armature ---------------------------------------------------------------
    def contacts_for(self, obj, action):
        """{'R': (frames, confidences), 'L': (...)}: the right foot's given, on markers or
        detected, the left foot's on markers or detected ([] when the rig has none); a
        confidence is None for a contact that was not detected."""
        args = self.args
        found = {}
        if args.contacts is not None:
            found["R"] = (list(args.contacts), [None] * len(args.contacts))
        for side in ("R", "L"):
            existing = [int(f) for f in self.markers.get_contacts(action, side)]
            if side not in found and existing and not args.detect:
                stored = self.markers.get_confidence(action, side)
                found[side] = (existing, [stored.get(f) for f in existing])
        missing = [side for side in ("R", "L") if side not in found]
        if not missing:
            return found
        try:
            detected = self.pipeline.detect_feet(obj, action, args.foot, with_left="L" in missing)
        except self.user_errors:
            if "R" in missing:
                raise
            detected = {}                       # the left foot is only reported
        for side in missing:
            c = detected.get(side)
            found[side] = (([int(f) for f in c.frames], [round(float(x), 3) for x in c.confidence])
                           if c is not None else ([], []))
        return found

    def retime_armature(self, obj, entry):
        args = self.args
        action = obj.animation_data.action
        entry.update(armature=obj.name, source_action=action.name,
                     fps=self.anim_io.scene_fps(self.bpy.context.scene))
        found = self.contacts_for(obj, action)
        contacts = found["R"][0]
        entry.update(contacts=contacts, contact_confidence=found["R"][1],
                     left_contacts=found["L"][0], left_contact_confidence=found["L"][1])
        if args.bpm is not None:
            mode, kw = "BPM", dict(bpm=args.bpm, beats_per_cycle=args.beats_per_cycle)
        elif args.period is not None:
            mode, kw = "FRAMES", dict(period=args.period)
        else:
            mode, kw = "MEDIAN", {}
        new_action, slot, result = self.pipeline.retime(
            obj, action, mode, in_place=args.in_place, loop=args.loop, contacts=contacts, **kw)
        action.use_fake_user = True            # keep the source in the saved file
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
                entry["error"] = str(err)
            entries.append(entry)
        if any(e["ok"] for e in entries):
            out = os.path.join(self.args.output_dir, os.path.splitext(os.path.basename(path))[0]
                               + ".blend")
            self.bpy.ops.wm.save_as_mainfile(filepath=os.path.abspath(out), copy=True,
                                             compress=True)
            for e in entries:
                if e["ok"]:
                    e["output"] = out
        return entries, summary


def _entry(path):
    return {"input": path, "ok": False, "error": None, "armature": None, "source_action": None,
            "action": None, "fps": None, "contacts": None, "cycle_lengths": None,
            "period": None, "frames": None, "output": None, "contact_confidence": None,
            "left_contacts": None, "left_contact_confidence": None}


def main(argv=None):
    args = parse_args(_bpy_env.script_args() if argv is None else argv)
    try:
        sys.stdout.reconfigure(line_buffering=True)      # keep our lines in order with Blender's
    except (AttributeError, ValueError):
        pass
    batch = Batch(args)
    print(f"deftnet batch_retime: using the {batch.where}", flush=True)
    os.makedirs(args.output_dir, exist_ok=True)
    inputs = expand_inputs(args.inputs)
    results = []
    for n, (path, problem) in enumerate(inputs, start=1):
        label = f"[{n}/{len(inputs)}] {os.path.basename(os.path.normpath(path)) or path}"
        try:
            if problem:
                raise InputError(problem)
            entries, summary = batch.run_input(path)
        except batch.user_errors as err:
            entries, summary = [dict(_entry(path), error=str(err))], []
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
        folder = os.path.dirname(os.path.abspath(args.report))
        os.makedirs(folder, exist_ok=True)
        with open(args.report, "w") as fh:
            json.dump({"results": results}, fh, indent=2)
            fh.write("\n")
    ok = sum(e["ok"] for e in results)
    print(f"deftnet batch_retime: {ok} of {len(results)} retimed", flush=True)
    return 0 if results and all(e["ok"] for e in results) else 1


if __name__ == "__main__":
    code = main()
    sys.stdout.flush()
    sys.exit(code)
