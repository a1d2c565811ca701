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
    """A bad input (a folder without motion files): reported in one line."""


def user_errors(package):
    """The exception types a script reports in one line: InputError and the package's
    ``DeftNetError`` (the installed extension's own class when that is the package used)."""
    return (InputError, submodule(package, "core.errors").DeftNetError)
