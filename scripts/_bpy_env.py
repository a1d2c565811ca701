"""Start ``bpy`` for a headless script.

Every script in ``scripts/`` runs two ways:

* inside Blender: ``blender --background [file] --python scripts/X.py -- ARGS``
  (``bpy`` is already imported; the script's own arguments follow ``--``);
* with the ``bpy`` wheel: ``python scripts/X.py ARGS``. Then ``BLENDER_USER_RESOURCES`` is
  pointed at a fresh temporary folder before ``bpy`` is imported (unless the caller set it),
  so a headless run never reads or writes the user's ``~/.config/blender``.

Which DeFT-Net package a script then uses is :mod:`_package`'s business.
"""
import os
import sys
import tempfile

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def script_args(argv: list[str] | None = None) -> list[str]:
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
