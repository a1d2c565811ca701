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
Bones: ``--mapping FILE.json`` (a rig mapping preset, e.g. one of deftnet_addon/presets/)
maps the canonical joints on every armature; without it, an armature's mapping table, else
the joints found from its structure. ``--foot BONE`` overrides the right ankle.

Report (``--report FILE.json``): ``{"results": [{"input", "ok", "error", "armature",
"source_action", "action", "fps", "contacts", "cycle_lengths", "period", "frames",
"output", "mapping", "mapping_confidence"}, ...]}``, one entry per armature (one per input
when it fails before an armature is found); ``contacts`` are source frames, ``frames`` is
the new action's [first, last] frame; ``mapping`` is {joint: bone} used (null when the rig
cannot be mapped), ``mapping_confidence`` 'preset', 'high', 'medium', 'low' or 'edited'.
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
                        help="right foot bone (default: from the rig mapping)")
    parser.add_argument("--mapping", metavar="FILE.json",
                        help="rig mapping preset (default: the armature's table, else found "
                             "from the rig's structure)")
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
        self.presets = mod("core.rig_presets")
        self.preset = None
        self.user_errors = (InputError, self.anim_io.AnimIOError, self.contacts_core.ContactError,
                            self.retime_core.RetimeError, self.skeleton.MappingError)

    # ---- one armature ---------------------------------------------------------------
    def contacts_for(self, obj, action):
        args = self.args
        if args.contacts is not None:
            return list(args.contacts), "given"
        if not args.detect:
            existing = self.markers.get_contacts(action)
            if len(existing):
                return [int(f) for f in existing], "markers"
        found = self.pipeline.detect(obj, action, self.mapping_for(obj))
        return [int(f) for f in found], "detected"

    def mapping_for(self, obj):
        """{joint: bone} given on the command line for ``obj`` (None: the rig's own)."""
        mapping = dict(self.presets.fit_preset(self.preset, obj.data.bones.keys())) \
            if self.preset else {}
        if self.args.foot:
            mapping["ankle_r"] = self.args.foot
        return mapping or None

    def record_mapping(self, obj, entry):
        """The mapping used in the report (none when the rig cannot be mapped)."""
        mapping = self.mapping_for(obj)
        try:
            entry["mapping"] = self.pipeline.rig_mapping(obj, mapping)
            entry["mapping_confidence"] = self.pipeline.mapping_confidence(obj, mapping)
        except self.skeleton.MappingError:
            entry["mapping"] = entry["mapping_confidence"] = None

    def retime_armature(self, obj, entry):
        args = self.args
        action = obj.animation_data.action
        entry.update(armature=obj.name, source_action=action.name,
                     fps=self.anim_io.scene_fps(self.bpy.context.scene))
        self.record_mapping(obj, entry)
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
            "period": None, "frames": None, "output": None, "mapping": None,
            "mapping_confidence": None}


def main(argv=None):
    args = parse_args(_bpy_env.script_args() if argv is None else argv)
    try:
        sys.stdout.reconfigure(line_buffering=True)      # keep our lines in order with Blender's
    except (AttributeError, ValueError):
        pass
    batch = Batch(args)
    if args.mapping:
        try:
            batch.preset = batch.presets.load_preset(args.mapping)[1]
        except batch.skeleton.MappingError as err:
            print(f"deftnet batch_retime: error: {err}", file=sys.stderr, flush=True)
            return 1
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
