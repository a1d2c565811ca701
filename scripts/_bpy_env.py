"""Start ``bpy`` for a headless script and find the DeFT-Net package to use.

Every script in ``scripts/`` runs two ways:

* inside Blender: ``blender --background [file] --python scripts/X.py -- ARGS``
  (``bpy`` is already imported; the script's own arguments follow ``--``);
* with the ``bpy`` wheel: ``python scripts/X.py ARGS``. Then ``BLENDER_USER_RESOURCES`` is
  pointed at a fresh temporary folder before ``bpy`` is imported (unless the caller set it),
  so a headless run never reads or writes the user's ``~/.config/blender``.

:func:`deftnet` returns the package: the *installed* extension when one is enabled in this
Blender (``bl_ext.<repo>.deftnet``), otherwise ``deftnet_addon`` from this repository
(imported, not registered: the headless scripts only call the functions of
``core`` and ``blender.*``), with the bundled onnxruntime wheel made importable.
"""
import importlib
import importlib.util
import os
import re
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
EXTENSION_ID = "deftnet"


def script_args(argv=None):
    """The script's own arguments: after ``--`` inside Blender, else ``sys.argv[1:]``."""
    argv = sys.argv if argv is None else argv
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    if os.path.basename(argv[0]).lower().startswith("blender"):
        return []
    return argv[1:]


def start_bpy():
    """Import and return ``bpy`` (with a temporary user folder when started from Python)."""
    if "bpy" not in sys.modules and not os.environ.get("BLENDER_USER_RESOURCES"):
        os.environ["BLENDER_USER_RESOURCES"] = tempfile.mkdtemp(prefix="deftnet_user_")
    import bpy
    return bpy


def enabled_extension():
    """Module name of an enabled DeFT-Net extension (``bl_ext.<repo>.deftnet``), or None."""
    bpy = start_bpy()
    for name in bpy.context.preferences.addons.keys():
        if name.startswith("bl_ext.") and name.rsplit(".", 1)[-1] == EXTENSION_ID:
            return name
    return None


def deftnet(prefer_installed=True):
    """``(package, where)``: the enabled extension, else the repository's ``deftnet_addon``."""
    start_bpy()
    name = enabled_extension() if prefer_installed else None
    if name is not None:
        package = importlib.import_module(name)
        return package, f"installed extension {name}"
    use_bundled_onnxruntime()
    return repository_package(), f"repository package {os.path.join(ROOT, 'deftnet_addon')}"


def this_platform():
    """This machine as a Blender extension platform name (``linux-x64``, ...)."""
    import platform
    arch = "arm64" if platform.machine().lower() in {"arm64", "aarch64"} else "x64"
    system = {"win32": "windows", "darwin": "macos"}.get(sys.platform, "linux")
    return f"{system}-{arch}"


def use_bundled_onnxruntime():
    """Make the onnxruntime wheel the extension bundles importable, as Blender does when it
    installs the extension, unless this Python already has onnxruntime: the wheel is
    unpacked once into ``.cache/`` of the repository (downloaded first when missing)."""
    if importlib.util.find_spec("onnxruntime") is not None:
        return
    import zipfile
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import build_extension
    abi = f"cp{sys.version_info.major}{sys.version_info.minor}"
    target = os.path.join(ROOT, ".cache", f"onnxruntime-{build_extension.ORT_VERSION}-{abi}")
    if not os.path.isdir(os.path.join(target, "onnxruntime")):
        wheels = [w for w in build_extension.fetch_wheels([this_platform()],
                                                          os.path.join(ROOT, "wheels"))
                  if f"-{abi}-" in os.path.basename(w)]
        with zipfile.ZipFile(wheels[0]) as wheel:
            wheel.extractall(target)
    sys.path.insert(0, target)


def repository_package():
    """``deftnet_addon`` from this repository, not registered: only the submodules a script
    asks for are imported."""
    sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
    import _repo  # noqa: F401
    return importlib.import_module("deftnet_addon")


def submodule(package, name):
    """``package.<name>`` imported, e.g. ``submodule(pkg, "blender.pipeline")``."""
    return importlib.import_module(f"{package.__name__}.{name}")


class InputError(Exception):
    """A bad input file or armature: reported in one line, the script goes on or exits 1."""


def user_errors(package):
    """The exception types a script reports in one line: InputError and the package's
    ``DeftNetError`` (the installed extension's own class when that is the package used)."""
    return (InputError, submodule(package, "core.errors").DeftNetError)


def first_line(err):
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
    """InputError for a BVH whose MOTION data Blender's importer would take silently but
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
        raise InputError(f"the BVH has NaN or infinite values in frame {max(frame, 1)} of its "
                         "MOTION data; fix or re-export the file")
    lines = data[motion:].split(b"\n")
    declared = re.match(rb"\s*Frames:\s*(\d+)", lines[1] if len(lines) > 1 else b"")
    rows = [ln.split() for ln in lines[3:] if ln.strip()]
    if declared and rows:
        width = len(rows[0])
        held = len(rows) - (len(rows[-1]) != width)
        if held < int(declared.group(1)):
            raise InputError(f"the BVH declares {int(declared.group(1))} frames but holds "
                             f"only {held} (truncated?); re-export the file")


def _ensure_bvh_importer(bpy):
    if not hasattr(bpy.ops.import_anim, "bvh") or "io_anim_bvh" not in \
            bpy.context.preferences.addons:
        import addon_utils
        addon_utils.enable("io_anim_bvh", default_set=True)


def load_input(path):
    """Open ``path`` as the current file: a .blend, or a .bvh through Blender's own importer
    (scene frame rate from the file) into an empty file. Returns ``"blend"`` or ``"bvh"``."""
    bpy = start_bpy()
    if not os.path.isfile(path):
        raise InputError(f"file not found: {path}")
    ext = os.path.splitext(path)[1].lower()
    if ext == ".blend":
        try:                      # an untrusted file's scripts never run, whatever the preference
            bpy.ops.wm.open_mainfile(filepath=os.path.abspath(path), load_ui=False,
                                     use_scripts=False)
        except RuntimeError as err:
            raise InputError(f"not a readable .blend file ({first_line(err)})") from None
        return "blend"
    if ext == ".bvh":
        _check_bvh_motion(path)
        bpy.ops.wm.read_homefile(use_empty=True)
        _ensure_bvh_importer(bpy)
        try:
            with _OutputKeptBack() as kept:
                result = bpy.ops.import_anim.bvh(filepath=os.path.abspath(path),
                                                 update_scene_fps=True,
                                                 update_scene_duration=True)
        except Exception as err:          # the importer raises whatever the parser hits
            raise InputError(f"not a readable .bvh file ({first_line(err)})") from None
        kept.replay()                     # a successful import's warnings stay visible
        if result != {'FINISHED'}:
            raise InputError("not a readable .bvh file (the importer cancelled)")
        return "bvh"
    raise InputError(f"unsupported file type {ext or '(none)'}; use .blend or .bvh")


def animated_armatures(name=""):
    """Armatures of the current file that have an action (only ``name`` when given)."""
    bpy = start_bpy()
    objs = [o for o in bpy.data.objects if o.type == 'ARMATURE']
    if name:
        objs = [o for o in objs if o.name == name]
        if not objs:
            raise InputError(f"no armature named {name!r}")
    if not objs:
        raise InputError("no armature in the file")
    animated = [o for o in objs if o.animation_data and o.animation_data.action]
    if not animated:
        raise InputError("no animated armature (no action assigned)")
    return animated
