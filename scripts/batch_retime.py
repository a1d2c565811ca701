"""Retime walks and dances in batch: every contact-to-contact cycle to one period.

    blender --background --python scripts/batch_retime.py -- INPUT... --output-dir DIR [options]
    python scripts/batch_retime.py INPUT... --output-dir DIR [options]      (bpy wheel)

INPUT is a .blend (each of its animated armatures), a .bvh, .fbx, .glb or .gltf (imported
with Blender's own importer, scene frame rate taken from the file) or a folder (its motion
files, in name order). Every action of each armature is retimed (or ``--action NAME``) into a
new action ``<source>.periodic`` with contact markers at start + k*P and a frame range. With
``--output-format blend`` (default) DIR/<input stem>.blend holds the untouched sources (kept
with a fake user) and the new actions; ``fbx``/``glb`` write DIR/<stem>.fbx/.glb with the
periodic actions (``--keep-source``: the sources too), ``bvh`` one .bvh per action, each with
a DIR/<stem>.contacts.json sidecar of the contacts (frames and seconds).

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
"output", "contacts_file", "mapping", "mapping_confidence", "contact_confidence",
"left_contacts", "left_contact_confidence"}, ...]}``, one entry per action (one per input
when it fails before an armature is found); ``contacts`` are source frames, ``frames`` is
the new action's [first, last] frame; ``mapping`` is {joint: bone} used (null when the rig
cannot be mapped), ``mapping_confidence`` 'preset', 'high', 'medium', 'low' or 'edited'.
``left_contacts`` are the left foot's (markers on the action, else detected; reported,
never used for retiming); a ``*_confidence`` list holds one value in [0, 1] per contact,
null for a contact that was given or marked by hand.
Past one process: ``--ray`` runs every input as a Ray task on a local cluster of ``--workers
N`` processes (default: the CPU count), ``--ray auto`` or ``--ray HOST:PORT`` on a running
cluster (inputs and outputs on storage every node sees; Ray: ``pip install -r
scripts/dev/cluster-requirements.txt``). The report is the serial one (input order), each
entry with its task's ``host`` and ``seconds``; progress lines come in completion order. A
worker that dies mid-task is retried on another; Ctrl-C cancels the tasks and exits 130.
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
import re
import sys
import traceback

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
import _bpy_env  # noqa: E402
import _package  # noqa: E402
import _cli  # noqa: E402
import _cluster  # noqa: E402  (imports no Ray until --ray is used)

PROG = "batch_retime.py"
INPUT_EXTENSIONS = (".blend", ".bvh", ".fbx", ".glb", ".gltf")
OUTPUT_FORMATS = ("blend", "fbx", "glb", "bvh")
#: Every task opens its input as the current file first (:mod:`_cluster` skips its reset).
TASK_OPENS_FILE = True


InputError = _package.InputError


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
    parser.add_argument("--action", metavar="NAME", default="",
                        help="only this action (default: every action of each armature)")
    parser.add_argument("--output-format", choices=OUTPUT_FORMATS, default="blend",
                        help="blend (default: source and periodic actions in one .blend), "
                             "fbx, glb or bvh (the periodic actions, plus a "
                             "<stem>.contacts.json sidecar)")
    parser.add_argument("--keep-source", action="store_true",
                        help="fbx/glb: export the source actions beside the periodic ones")
    parser.add_argument("--foot", metavar="BONE", default="",
                        help="right foot bone (default: from the rig mapping)")
    parser.add_argument("--mapping", metavar="FILE.json",
                        help="rig mapping preset (default: the armature's table, else found "
                             "from the rig's structure)")
    parser.add_argument("--report", metavar="FILE.json", help="write the JSON report here")
    parser.add_argument("--in-place", action="store_true", help="remove the root's progress")
    parser.add_argument("--loop", action="store_true", help="make the result loop seamlessly")
    parser.add_argument("--overwrite", action="store_true",
                        help="replace outputs (and the report) that already exist")
    _cluster.add_options(parser)
    args = parser.parse_args(argv)
    _cluster.check_options(parser, args)
    if args.beats_per_cycle is not None and args.bpm is None:
        parser.error("--beats-per-cycle needs --bpm")
    if args.keep_source and args.output_format not in ("fbx", "glb"):
        parser.error("--keep-source needs --output-format fbx or glb")
    if args.beats_per_cycle is None:
        args.beats_per_cycle = 2.0
    return args


def output_path(output_dir, path, fmt="blend", suffix=""):
    """The file an input is retimed into (``suffix`` tells apart several BVH outputs)."""
    stem = os.path.splitext(os.path.basename(path))[0]
    return os.path.join(output_dir, f"{stem}{suffix}.{fmt}")


def sidecar_path(output_dir, path):
    """The contacts sidecar written beside a .fbx/.glb/.bvh output."""
    stem = os.path.splitext(os.path.basename(path))[0]
    return os.path.join(output_dir, f"{stem}.contacts.json")


def path_conflict(args, inputs):
    """Why the run would lose or overwrite a file (one line), or None when it is safe."""
    out_dir = args.output_dir
    if os.path.exists(out_dir) and not os.path.isdir(out_dir):
        return f"--output-dir is a file, not a folder: {out_dir}"
    files = [p for p, problem in inputs if problem is None]
    outputs = {}
    for path in files:
        planned = [output_path(out_dir, path, args.output_format)]
        if args.output_format != "blend":
            planned.append(sidecar_path(out_dir, path))
        for out in planned:
            if any(_cli.same_file(out, p) for p in files):
                return f"the output {out} would overwrite an input; choose another --output-dir"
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
                out.append((path, "folder holds no " + ", ".join(INPUT_EXTENSIONS) + " files"))
            out.extend((f, None) for f in files)
        else:
            out.append((path, None))
    return out


class Batch:
    """The add-on functions and the per-input work."""

    def __init__(self, args):
        self.args = args
        self.bpy = _bpy_env.start_bpy()
        self.pkg, self.where = _package.deftnet()
        mod = lambda name: _package.submodule(self.pkg, name)
        self.anim_io = mod("blender.anim_io")
        self.exchange = mod("blender.exchange")
        self.files = mod("blender.files")
        self.markers = mod("blender.markers")
        self.pipeline = mod("blender.pipeline")
        self.output_files = mod("core.output_files")
        self.presets = mod("core.rig_presets")
        self.skeleton = mod("core.skeleton")
        self.preset = None
        self.user_errors = _package.user_errors(self.pkg)

    # ---- one action ---------------------------------------------------------------------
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
            detected = self.pipeline.detect_feet(obj, action, self.mapping_for(obj),
                                                 with_left="L" in missing)
        except self.user_errors:
            if "R" in missing:
                raise
            detected = {}                       # the left foot is only reported
        for side in missing:
            c = detected.get(side)
            found[side] = (([int(f) for f in c.frames], [round(float(x), 3) for x in c.confidence])
                           if c is not None else ([], []))
        return found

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

    def actions_of(self, obj):
        """The actions of ``obj`` to retime (every one, or ``--action``)."""
        actions = self.anim_io.armature_actions(obj)
        if self.args.action:
            actions = [a for a in actions if a.name == self.args.action]
            if not actions:
                raise InputError(f"armature {obj.name!r} has no action named {self.args.action!r}")
        return actions

    def retime_action(self, obj, action, entry):
        """Retime ``action`` of ``obj`` into a new action; fills ``entry``."""
        args = self.args
        entry.update(armature=obj.name, source_action=action.name,
                     fps=self.anim_io.scene_fps(self.bpy.context.scene))
        self.record_mapping(obj, entry)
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
        if action.library is None:
            action.use_fake_user = True        # keep the source in the saved file
        entry.update(action=new_action.name, cycle_lengths=[float(x) for x in result.cycle_lengths],
                     period=float(result.period),
                     frames=[int(result.motion.frames[0]), int(result.motion.frames[-1])])
        return new_action, slot, result

    def retime_armature(self, path, obj):
        """Entries and the results (obj, new action, slot, result) for every action of ``obj``."""
        entries, made = [], []
        try:
            actions = self.actions_of(obj)
        except InputError as err:
            return [dict(_entry(path), armature=obj.name, error=str(err))], made
        for action in actions:
            entry = _entry(path)
            try:
                made.append((obj,) + self.retime_action(obj, action, entry))
                entry["ok"] = True
            except self.user_errors as err:
                entry["error"] = _cli.one_line(err)
            entries.append(entry)
        return entries, made

    def run_input(self, path):
        """Entries for one input file (raises a user error before any armature is found)."""
        self.exchange.open_input(path)
        entries, made = [], []
        for obj in self.exchange.animated_armatures(self.args.armature):
            more, results = self.retime_armature(path, obj)
            entries += more
            made += results
        shown = set()
        for obj, new_action, slot, result in made:          # each armature plays its first
            if obj.name not in shown:
                self.pipeline.show_result(obj, self.bpy.context.scene, new_action, slot, result,
                                          self.args.loop)
                shown.add(obj.name)
        done = [e for e in entries if e["ok"]]
        if done:
            try:
                self.write_outputs(path, done, made)
            except self.user_errors as err:
                for e in done:
                    e.update(ok=False, error=_cli.one_line(err), output=None, contacts_file=None)
        summary = [f"{len(e['contacts']) - 1} cycles, P={e['period']:g}" for e in entries
                   if e["ok"]]
        return entries, summary

    # ---- outputs ------------------------------------------------------------------------
    def write_outputs(self, path, done, made):
        """Write the input's results in the chosen format (verified) and fill ``output``."""
        fmt, out_dir = self.args.output_format, self.args.output_dir
        if fmt == "blend":
            out = output_path(out_dir, path)
            self.files.save_blend_copy(
                out, [e["source_action"] for e in done] + [e["action"] for e in done])
            for e in done:
                e["output"] = out
            return
        sidecar = sidecar_path(out_dir, path)
        finals = self.planned_files(path, made)
        text = self.contacts_json(path, made, finals)
        names = [(obj.name, action.name) for obj, action, _slot, _result in made]
        self.export_files(made, finals)                     # the open file is gone after this
        self.output_files.write_text(sidecar, text)
        for key, out in zip(names, finals):
            entry = next(e for e in done if (e["armature"], e["action"]) == key)
            entry.update(output=out, contacts_file=sidecar)

    def planned_files(self, path, made):
        """The output file of each result: one file, or one .bvh per action."""
        fmt, out_dir = self.args.output_format, self.args.output_dir
        if fmt != "bvh" or len(made) == 1:
            return [output_path(out_dir, path, fmt)] * len(made)
        return [output_path(out_dir, path, fmt, "." + _safe(f"{obj.name}.{action.name}"))
                for obj, action, _slot, _result in made]

    def export_files(self, made, finals):
        """Export the periodic actions to ``finals`` under temporary names, read every file
        back (this replaces the open file), then rename them."""
        fmt = self.args.output_format
        keep = [r[1] for r in made]
        if self.args.keep_source:
            keep += [self.bpy.data.actions[e] for e in {r[1]["deftnet_source"] for r in made}]
        armatures = list({obj.name: obj for obj, *_ in made}.values())
        lengths = {a.name: int(round(a.frame_range[1] - a.frame_range[0])) + 1 for a in keep}
        if fmt == "bvh":
            jobs = [(final, [obj], [action]) for final, (obj, action, _s, _r) in zip(finals, made)]
        else:
            self.exchange.keep_only_actions(keep)
            jobs = [(finals[0], armatures, keep)]
        jobs = [(final, [[b.name for b in o.data.bones] for o in objs], objs,
                 [lengths[a.name] for a in actions], actions) for final, objs, actions in jobs]
        written = []
        try:
            for final, _rigs, objs, _lengths, actions in jobs:
                if final in written or (os.path.exists(final) and not self.args.overwrite):
                    raise self.output_files.OutputError(
                        f"{final} already exists; pass --overwrite to replace it")
                self.output_files.remove_stale(final)
                written.append(final)
                self.exchange.export_motion(self.output_files.temporary_path(final), fmt, objs,
                                            actions)
            for final, rigs, _objs, counts, _actions in jobs:     # replaces the open file
                self.exchange.check_written(self.output_files.temporary_path(final), rigs,
                                            counts)
        except self.user_errors:
            for final in written:
                self.output_files.discard(self.output_files.temporary_path(final))
            raise
        for final in written:
            self.output_files.commit(self.output_files.temporary_path(final), final)

    def contacts_json(self, path, made, finals):
        """The sidecar: every periodic action's contacts as Blender frames and as seconds
        from the clip's first frame (an engine's clip time: every exported clip starts at 0)."""
        fps = self.anim_io.scene_fps(self.bpy.context.scene)
        actions = [{"armature": obj.name, "action": action.name,
                    "source_action": action["deftnet_source"], "file": os.path.basename(out),
                    "period": float(result.period),
                    "frames": [int(result.motion.frames[0]), int(result.motion.frames[-1])],
                    "contacts": [{"frame": int(f),
                                  "time_s": round((f - result.motion.frames[0]) / fps, 6)}
                                 for f in result.contacts]}
                   for (obj, action, _slot, result), out in zip(made, finals)]
        return json.dumps({"input": path, "fps": fps, "format": self.args.output_format,
                           "actions": actions}, indent=2) + "\n"


def _safe(name):
    """``name`` usable in a file name."""
    return re.sub(r"[^\w.-]+", "_", name).strip("._") or "action"


def _entry(path):
    return {"input": path, "ok": False, "error": None, "armature": None, "source_action": None,
            "action": None, "fps": None, "contacts": None, "cycle_lengths": None,
            "period": None, "frames": None, "output": None, "contacts_file": None,
            "mapping": None, "mapping_confidence": None, "contact_confidence": None,
            "left_contacts": None, "left_contact_confidence": None}


def process_input(batch, path, problem=None):
    """``(entries, summary)`` of one input: its report entries and the ``P=`` summaries of
    what was retimed. Never raises: a failure is in the entries (the serial loop and the Ray
    tasks both use this)."""
    try:
        if problem:
            raise InputError(problem)
        return batch.run_input(path)
    except batch.user_errors as err:
        return [dict(_entry(path), error=_cli.one_line(err))], []
    except Exception as err:                          # keep going; say what broke
        traceback.print_exc()
        return [dict(_entry(path), error=f"{type(err).__name__}: {err}")], []


def progress_line(label, entries, summary):
    """The console line of one finished input."""
    failed = [e for e in entries if not e["ok"]]
    if not failed:
        return f"{label} ... ok ({'; '.join(summary)})"
    msgs = "; ".join((f"{e['armature']}: " if e["armature"] and len(entries) > 1 else "")
                     + e["error"] for e in failed)
    done = f" ({'; '.join(summary)} done)" if summary else ""
    return f"{label} ... FAILED: {msgs}{done}"


def worker_state(args):
    """The per-process state of a Ray worker: bpy booted, the add-on loaded (:mod:`_cluster`)."""
    batch = Batch(args)
    if args.mapping:
        batch.preset = batch.presets.load_preset(args.mapping)[1]
    return batch


def run_task(batch, task):
    """One Ray task: ``task`` is ``(path, problem)``; returns :func:`process_input`'s pair."""
    return process_input(batch, *task)


def run_serial(args, inputs, label):
    """Every input in this process; the report entries (input order)."""
    batch = worker_state(args)
    print(f"deftnet batch_retime: using the {batch.where}", flush=True)
    results = []
    for n, (path, problem) in enumerate(inputs):
        entries, summary = process_input(batch, path, problem)
        results.extend(entries)
        print(progress_line(label(n), entries, summary), flush=True)
    return results


def run_cluster(args, inputs, label):
    """Every input as a Ray task (:mod:`_cluster`); the report entries in input order, each
    with the ``host`` and ``seconds`` of its task."""
    def outcome(n, result):                 # a task the cluster lost is a failed input
        if isinstance(result, _cluster.LostTask):
            return [dict(_entry(inputs[n][0]), error=str(result))], []
        return result

    _cluster.import_ray()                 # a missing Ray is one line, before anything else
    where = "a local Ray cluster" if args.ray == "local" else f"the Ray cluster {args.ray}"
    print(f"deftnet batch_retime: running on {where}", flush=True)
    done = _cluster.run(args, "batch_retime", args, inputs,
                        lambda n, result: print(progress_line(label(n), *outcome(n, result)),
                                                flush=True))
    return [dict(e, host=host, seconds=seconds)
            for n, (result, host, seconds) in enumerate(done) for e in outcome(n, result)[0]]


def _core(name):
    """A pure ``core`` module of the repository package (the Ray driver never boots bpy)."""
    return _package.submodule(_package.repository_package(), name)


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
    if args.mapping:
        try:
            _core("core.rig_presets").load_preset(args.mapping)
        except _package.user_errors(_package.repository_package()) as err:
            return _cli.fail(PROG, err)

    def label(n):
        path = inputs[n][0]
        return f"[{n + 1}/{len(inputs)}] {os.path.basename(os.path.normpath(path)) or path}"

    if args.ray is None:
        results = run_serial(args, inputs, label)
    else:
        try:
            results = run_cluster(args, inputs, label)
        except _cluster.ClusterError as err:
            return _cli.usage_error(PROG, err)
        except _cluster.Interrupted as err:
            return _cluster.interrupted(PROG, err)
    if args.report:
        output_files = _core("core.output_files")
        try:
            output_files.write_text(args.report, json.dumps({"results": results}, indent=2) + "\n")
        except output_files.OutputError as err:
            return _cli.fail(PROG, err)
    ok = sum(e["ok"] for e in results)
    print(f"deftnet batch_retime: {ok} of {len(results)} retimed", flush=True)
    return 0 if results and all(e["ok"] for e in results) else 1


if __name__ == "__main__":
    _cli.leave(main())
