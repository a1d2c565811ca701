"""Make ``deftnet_addon.core`` importable from the repository without Blender.

``deftnet_addon/__init__.py`` registers the add-on and imports ``bpy``; headless numpy
scripts only need the pure ``core`` package, so the parent package is stubbed (unless a
real one is already imported, e.g. inside Blender).
"""
import os
import sys
import types

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))


def ensure_core():
    """Put the repository on sys.path and stub ``deftnet_addon`` if needed."""
    if ROOT not in sys.path:
        sys.path.insert(0, ROOT)
    if "deftnet_addon" not in sys.modules:
        pkg = types.ModuleType("deftnet_addon")
        pkg.__path__ = [os.path.join(ROOT, "deftnet_addon")]
        pkg.__file__ = os.path.join(ROOT, "deftnet_addon", "__init__.py")
        sys.modules["deftnet_addon"] = pkg


ensure_core()
