"""Start ``bpy`` for a headless script and find the DeFT-Net package to use.

Every script in ``scripts/`` runs two ways:

* inside Blender: ``blender --background [file] --python scripts/X.py -- ARGS``
  (``bpy`` is already imported; the script's own arguments follow ``--``);
* with the ``bpy`` wheel: ``python scripts/X.py ARGS``. Then ``BLENDER_USER_RESOURCES`` is
  pointed at a fresh temporary folder before ``bpy`` is imported (unless the caller set it),
  so a headless run never reads or writes the user's ``~/.config/blender``.

:func:`deftnet` returns the package: the *installed* extension when one is enabled in this
Blender (``bl_ext.<repo>.deftnet``), otherwise ``deftnet_addon`` from this repository
(neither registered nor its ``__init__`` run: the headless scripts only call the functions of
``core`` and ``blender.{anim_io,markers,pipeline}``).
"""
import importlib
import os
import sys
import tempfile
import types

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
    return repository_package(), f"repository package {os.path.join(ROOT, 'deftnet_addon')}"


def repository_package():
    """``deftnet_addon`` from this repository, *without* running its ``__init__`` (which
    imports the UI modules): only the submodules a script asks for are imported."""
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    if "deftnet_addon" not in sys.modules:
        package = types.ModuleType("deftnet_addon")
        package.__path__ = [os.path.join(ROOT, "deftnet_addon")]
        package.__file__ = os.path.join(ROOT, "deftnet_addon", "__init__.py")
        sys.modules["deftnet_addon"] = package
    return sys.modules["deftnet_addon"]


def submodule(package, name):
    """``package.<name>`` imported, e.g. ``submodule(pkg, "blender.pipeline")``."""
    return importlib.import_module(f"{package.__name__}.{name}")
