"""Start ``bpy`` for a headless script.

Every script in ``scripts/`` runs two ways:

* inside Blender: ``blender --background [file] --python scripts/X.py -- ARGS``
  (``bpy`` is already imported; the script's own arguments follow ``--``);
* with the ``bpy`` wheel: ``python scripts/X.py ARGS``. Then ``BLENDER_USER_RESOURCES`` is
  pointed at a fresh temporary folder before ``bpy`` is imported (unless the caller set it),
  so a headless run never reads or writes the user's ``~/.config/blender``; that folder and
  Blender's session folder are removed when the script leaves (:func:`discard_temporary`).

Which DeFT-Net package a script then uses is :mod:`_package`'s business.
"""
import atexit
import os
import shutil
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def inside_blender(argv: list[str] | None = None) -> bool:
    """True when the process is Blender itself (``blender --python``), not the bpy wheel."""
    argv = sys.argv if argv is None else argv
    return os.path.basename(argv[0]).lower().startswith("blender")


def script_args(argv: list[str] | None = None) -> list[str]:
    """The script's own arguments: after ``--`` inside Blender, else ``sys.argv[1:]``."""
    argv = sys.argv if argv is None else argv
    if "--" in argv:
        return argv[argv.index("--") + 1:]
    if inside_blender(argv):
        return []
    return argv[1:]


_TEMPORARY: list[str] = []   # the user folder temporary_user_folder made, while it exists


def temporary_user_folder() -> str:
    """Point ``BLENDER_USER_RESOURCES`` at a fresh temporary folder (call before ``bpy`` is
    imported); :func:`discard_temporary` removes it."""
    folder = tempfile.mkdtemp(prefix="deftnet_user_")
    os.environ["BLENDER_USER_RESOURCES"] = folder
    _TEMPORARY.append(folder)
    return folder


def start_bpy():
    """Import and return ``bpy`` (with a temporary user folder when started from Python)."""
    if "bpy" not in sys.modules and not os.environ.get("BLENDER_USER_RESOURCES"):
        temporary_user_folder()
    import bpy
    return bpy


def discard_temporary() -> None:
    """Remove the folder :func:`temporary_user_folder` made and, under the bpy wheel,
    Blender's session folder (``blender_*`` in the temporary directory; Blender itself
    removes its own). A bpy-wheel process that leaves without interpreter teardown
    (``_cli.leave``) would otherwise leave both behind: a few hundred MB each time once the
    extension is installed there."""
    if "bpy" in sys.modules and not inside_blender():
        session = sys.modules["bpy"].app.tempdir
        if os.path.basename(os.path.normpath(session)).startswith("blender_"):
            shutil.rmtree(session, ignore_errors=True)
    while _TEMPORARY:
        shutil.rmtree(_TEMPORARY.pop(), ignore_errors=True)


atexit.register(discard_temporary)   # a normal exit; _cli.leave calls it before os._exit
