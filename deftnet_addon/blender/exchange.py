"""Motion files in and out through Blender's own importers and exporters.

Inputs: .blend (opened with its scripts disabled), .bvh, .fbx, .glb/.gltf (imported into an
empty file with the frame rate the file gives). Outputs: the periodic actions as .fbx, .glb
or .bvh, written under a temporary name, read back and checked, then renamed.
"""
import os
import re
import sys
import tempfile
from collections.abc import Iterable, Sequence

import bpy
import numpy as np

from ..core import bvh, gltf
from ..core.errors import DeftNetError
from ..core.motion import check_sampling


class ExchangeError(DeftNetError, ValueError):
    """A file that cannot be read or written (unreadable, unsupported, no animated armature)."""


def first_line(err: BaseException) -> str:
    """The message that matters in an operator error (the last ``XError: ...`` line of a
    wrapped Python traceback, else the last line that is not traceback noise)."""
    lines = [ln.strip() for ln in str(err).strip().splitlines() if ln.strip()]
    for ln in reversed(lines):
        if re.match(r"^[A-Za-z_.]*(Error|Exception|Warning)\b: ", ln) \
                and not ln.startswith("Error: Python:"):
            return ln.removeprefix("Error: ")
    for ln in reversed(lines):
        if not ln.startswith(("Traceback", "File ", "Error: Python:", "Location:", "^", "~")):
            return ln.removeprefix("Error: ")
    return lines[-1] if lines else type(err).__name__


class _OutputKeptBack:
    """Hold back what is written to the stdout and stderr file descriptors (Blender logs an
    operator's Python traceback there itself) so that a failure can be said in one line;
    :meth:`replay` writes it out after all (for a success, whose warnings matter)."""

    def __enter__(self):
        self._held = []
        for fd, stream in ((1, sys.stdout), (2, sys.stderr)):
            stream.flush()
            file = tempfile.TemporaryFile(mode="w+b")
            self._held.append((fd, stream, file, os.dup(fd)))
            os.dup2(file.fileno(), fd)
        return self

    def __exit__(self, *exc):
        for fd, stream, _file, saved in self._held:
            stream.flush()
            os.dup2(saved, fd)
            os.close(saved)
        return False

    def replay(self):
        """Write what was held back to where it was going."""
        for _fd, stream, file, _saved in self._held:
            file.seek(0)
            stream.write(file.read().decode("utf-8", "replace"))
            stream.flush()
            file.close()


def _check_bvh_motion(path):
    """ExchangeError for a BVH whose MOTION data Blender's importer would take silently but
    wrongly: NaN or infinite values (they become rest poses), or fewer frames than the file
    declares (a truncated file)."""
    with open(path, "rb") as fh:
        data = fh.read()
    motion = data.find(b"MOTION")
    if motion < 0:
        return                                  # the importer says what is wrong
    found = re.search(rb"(?i)(?<![\w.])[-+]?(nan|inf|infinity)(?![\w.])", data[motion:])
    if found:
        frame = data[motion:motion + found.start()].count(b"\n") - 2   # after Frames:, Frame Time:
        raise ExchangeError(f"the BVH has NaN or infinite values in frame {max(frame, 1)} "
                            "of its MOTION data; fix or re-export the file")
    lines = data[motion:].split(b"\n")
    declared = re.match(rb"\s*Frames:\s*(\d+)", lines[1] if len(lines) > 1 else b"")
    frame_time = re.match(rb"\s*Frame Time:\s*(\S+)", lines[2] if len(lines) > 2 else b"")
    try:
        fps = 1.0 / float(frame_time.group(1))
    except (AttributeError, ValueError, ZeroDivisionError):
        fps = None                              # the importer says what is wrong
    if declared and fps:                        # refuse before the importer spends its time
        check_sampling(fps, int(declared.group(1)), "the BVH")
    rows = [ln.split() for ln in lines[3:] if ln.strip()]
    if declared and rows:
        width = len(rows[0])
        held = len(rows) - (len(rows[-1]) != width)
        if held < int(declared.group(1)):
            raise ExchangeError(f"the BVH declares {int(declared.group(1))} frames but holds "
                                f"only {held} (truncated?); re-export the file")


# extension -> (Blender add-on, operator, its options): Blender's own importers
IMPORTERS = {
    ".bvh": ("io_anim_bvh", "import_anim.bvh",
             dict(update_scene_fps=True, update_scene_duration=True)),
    ".fbx": ("io_scene_fbx", "import_scene.fbx", {}),
    ".glb": ("io_scene_gltf2", "import_scene.gltf", {}),
    ".gltf": ("io_scene_gltf2", "import_scene.gltf", {}),
}
INPUT_EXTENSIONS = (".blend",) + tuple(IMPORTERS)


def _importer(ext):
    addon, op, options = IMPORTERS[ext]
    if addon not in bpy.context.preferences.addons:
        import addon_utils
        addon_utils.enable(addon, default_set=True)
    group, name = op.split(".")
    return getattr(getattr(bpy.ops, group), name), options


def _gltf_frame_rate(path):
    """The rate a glTF file's keys were sampled at (glTF stores no frame rate), else 24."""
    try:
        return gltf.key_rate(gltf.read_json(path)) or 24.0
    except gltf.GLTFError as err:
        raise ExchangeError(f"not a readable glTF file ({err})") from None


def _import_file(path, ext):
    """Import ``path`` with Blender's own importer into an empty file (frame rate from the
    file: BVH and FBX store it, a glTF's is the rate of its keys)."""
    if ext == ".bvh":
        _check_bvh_motion(path)
    bpy.ops.wm.read_homefile(use_empty=True)
    if ext in (".glb", ".gltf"):
        fps = _gltf_frame_rate(path)
        bpy.context.scene.render.fps = max(1, int(round(fps)))
        bpy.context.scene.render.fps_base = bpy.context.scene.render.fps / fps
    operator, options = _importer(ext)
    kind = ext.lstrip(".")
    try:
        with _OutputKeptBack() as kept:
            result = operator(filepath=os.path.abspath(path), **options)
    except Exception as err:              # the importers raise whatever their parser hits
        raise ExchangeError(f"not a readable .{kind} file ({first_line(err)})") from None
    kept.replay()                         # a successful import's warnings stay visible
    if result != {'FINISHED'}:
        raise ExchangeError(f"not a readable .{kind} file (the importer cancelled)")


def open_input(path: str) -> str:
    """Open ``path`` as the current file: a .blend (its scripts disabled), or a .bvh, .fbx,
    .glb or .gltf through Blender's own importer into an empty file. Returns the extension's
    name (``"blend"``, ``"bvh"``, ...)."""
    if not os.path.isfile(path):
        raise ExchangeError(f"file not found: {path}")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".blend":
        try:                      # an untrusted file's scripts never run, whatever the preference
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False,
                                     use_scripts=False)
        except RuntimeError as err:
            raise ExchangeError(f"not a readable .blend file ({first_line(err)})") from None
    elif ext in IMPORTERS:
        _import_file(path, ext)
    else:
        raise ExchangeError(f"unsupported file type {ext or '(none)'}; use "
                            + ", ".join(INPUT_EXTENSIONS))
    return ext.lstrip(".")


def animated_armatures(name: str = "") -> "list[bpy.types.Object]":
    """Armatures of the current file that have an action (only ``name`` when given)."""
    objs = [o for o in bpy.data.objects if o.type == 'ARMATURE']
    if name:
        objs = [o for o in objs if o.name == name]
        if not objs:
            raise ExchangeError(f"no armature named {name!r}")
    if not objs:
        raise ExchangeError("no armature in the file")
    animated = [o for o in objs if o.animation_data and o.animation_data.action]
    if not animated:
        raise ExchangeError("no animated armature (no action assigned)")
    return animated


# ---- writing ------------------------------------------------------------------------------
OUTPUT_FORMATS = ("blend", "fbx", "glb", "bvh")


def _run(operator, **options):
    """Call a Blender I/O operator with the options this Blender's version knows (the
    exporters gain and rename options between releases)."""
    known = set(operator.get_rna_type().properties.keys())
    return operator(**{k: v for k, v in options.items() if k in known})


def _select_only(objects):
    for obj in bpy.context.view_layer.objects:
        obj.select_set(obj in objects)
    bpy.context.view_layer.objects.active = objects[0]


def keep_only_actions(actions: "Iterable[bpy.types.Action]") -> None:
    """Remove every other action from the file, so that exporters that write "all actions"
    write exactly these (call only when the file is not saved afterwards)."""
    keep = {a.name for a in actions}
    for action in [a for a in bpy.data.actions if a.name not in keep]:
        bpy.data.actions.remove(action)


def export_motion(path: str, fmt: str, armatures: "Sequence[bpy.types.Object]",
                  actions: "Sequence[bpy.types.Action]") -> None:
    """Write ``armatures`` with ``actions`` to ``path``: FBX (one take per action), GLB (one
    animation per action) or BVH (one armature, one action), baked on every frame at the
    scene's frame rate, bone names and rest pose as they are. FBX and GLB write every action
    in the file that keys the armatures: call :func:`keep_only_actions` first."""
    _select_only(list(armatures))
    scene = bpy.context.scene
    if fmt == "fbx":
        _run(bpy.ops.export_scene.fbx, filepath=path, use_selection=True,
             object_types={'ARMATURE'}, add_leaf_bones=False, bake_anim=True,
             bake_anim_use_all_actions=True, bake_anim_use_nla_strips=False,
             bake_anim_force_startend_keying=True, bake_anim_step=1.0,
             bake_anim_simplify_factor=0.0, use_armature_deform_only=False)
    elif fmt == "glb":
        _run(bpy.ops.export_scene.gltf, filepath=path, export_format='GLB', use_selection=True,
             export_animations=True, export_animation_mode='ACTIONS', export_force_sampling=True,
             export_frame_step=1, export_optimize_animation_size=False,
             export_anim_slide_to_zero=True, export_def_bones=False, export_materials='NONE')
    elif fmt == "bvh":
        (obj,), (action,) = armatures, actions
        obj.animation_data.action = action
        first, last = (int(round(f)) for f in action.frame_range)
        scene.frame_start, scene.frame_end = first, last
        _run(bpy.ops.export_anim.bvh, filepath=path, frame_start=first, frame_end=last,
             rotate_mode='NATIVE', root_transform_only=False)
        _bvh_to_world_y_up(path, obj)
    else:
        raise ExchangeError(f"unknown output format {fmt!r}; use {', '.join(OUTPUT_FORMATS)}")
    if not os.path.isfile(path):
        raise ExchangeError(f"the {fmt.upper()} exporter wrote nothing to {path}")


def _bvh_to_world_y_up(path, obj):
    """Blender's BVH exporter writes armature space, Z up; BVH readers (Blender's own
    importer included) expect Y up. Re-express the file in world space, Y up, so that it
    drops back where the rig stands (the object's transform is baked in)."""
    from bpy_extras.io_utils import axis_conversion
    to_file = np.array(axis_conversion(from_forward='Y', from_up='Z', to_forward='-Z',
                                       to_up='Y').to_4x4()) @ np.array(obj.matrix_world)
    with open(path, encoding="utf-8") as fh:
        text = fh.read()
    text = bvh.transform_bvh(text, to_file[:3, :3], to_file[:3, 3])
    with open(path, "w", encoding="utf-8") as fh:
        fh.write(text)


def check_written(path: str, rigs: Iterable[Iterable[str]], frame_counts: Iterable[int]) -> None:
    """Import ``path`` into an empty file and check it: armatures with exactly the bone names
    of ``rigs`` (a list of bone-name lists) and, for each expected action length in
    ``frame_counts``, an action of that many frames (±1). Replaces the current file."""
    try:
        open_input(path)
    except ExchangeError as err:
        raise ExchangeError(f"{path} does not read back ({err})") from None
    found = sorted(sorted(b.name for b in o.data.bones)
                   for o in bpy.data.objects if o.type == 'ARMATURE')
    if found != sorted(sorted(bones) for bones in rigs):
        raise ExchangeError(f"{path} reads back without the rig's bones")
    lengths = sorted(int(round(a.frame_range[1] - a.frame_range[0])) + 1 for a in bpy.data.actions)
    for count in frame_counts:
        match = next((n for n in lengths if abs(n - count) <= 1), None)
        if match is None:
            raise ExchangeError(f"{path} reads back without a {count}-frame action")
        lengths.remove(match)
