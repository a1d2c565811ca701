"""The DeFT-Net package a headless script uses.

:func:`deftnet` returns the *installed* extension when one is enabled in this Blender
(``bl_ext.<repo>.deftnet``), otherwise ``deftnet_addon`` from this repository (imported, not
registered: the headless scripts only call the functions of ``core`` and ``blender.*``).
For the repository package, onnxruntime is this Python's own when it has one, else the wheel
the extension bundles, if the build has fetched it into ``wheels/`` (nothing is downloaded
here: without either, the predictors report that onnxruntime is missing).
"""
import glob
import importlib
import importlib.util
import os
import platform
import sys
import zipfile

import _bpy_env

EXTENSION_ID = "deftnet"


class InputError(Exception):
    """A bad input (a folder without motion files): reported in one line."""


def enabled_extension() -> str | None:
    """Module name of an enabled DeFT-Net extension (``bl_ext.<repo>.deftnet``), or None."""
    bpy = _bpy_env.start_bpy()
    for name in bpy.context.preferences.addons.keys():
        if name.startswith("bl_ext.") and name.rsplit(".", 1)[-1] == EXTENSION_ID:
            return name
    return None


def deftnet(prefer_installed: bool = True):
    """``(package, where)``: the enabled extension, else the repository's ``deftnet_addon``."""
    _bpy_env.start_bpy()
    name = enabled_extension() if prefer_installed else None
    if name is not None:
        return importlib.import_module(name), f"installed extension {name}"
    use_fetched_onnxruntime()
    return repository_package(), f"repository package {os.path.join(_bpy_env.ROOT, 'deftnet_addon')}"


def use_fetched_onnxruntime() -> bool:
    """Make the onnxruntime wheel in ``wheels/`` (fetched by ``scripts/dev/build_extension.py``)
    importable, unpacked once into ``.cache/``, unless this Python already has onnxruntime.
    True when onnxruntime can be imported afterwards."""
    if importlib.util.find_spec("onnxruntime") is not None:
        return True
    abi = f"cp{sys.version_info.major}{sys.version_info.minor}"
    wheels = sorted(w for w in glob.glob(os.path.join(_bpy_env.ROOT, "wheels",
                                                      f"onnxruntime-*-{abi}-{abi}-*.whl"))
                    if _fits_this_machine(os.path.basename(w)))
    if not wheels:
        return False
    target = os.path.join(_bpy_env.ROOT, ".cache", os.path.basename(wheels[-1])[:-len(".whl")])
    if not os.path.isdir(os.path.join(target, "onnxruntime")):
        with zipfile.ZipFile(wheels[-1]) as wheel:
            wheel.extractall(target)
    sys.path.insert(0, target)
    return True


def _fits_this_machine(wheel_name: str) -> bool:
    """Whether a wheel's platform tag is this machine's (the wheel cache holds every platform's
    after an ``--all-platforms`` build)."""
    tag = wheel_name[:-len(".whl")].rsplit("-", 1)[-1]
    machine = platform.machine().lower()
    arch = "arm64" if machine in {"arm64", "aarch64"} else "x86_64"
    if sys.platform == "win32":
        return tag == ("win_arm64" if arch == "arm64" else "win_amd64")
    if sys.platform == "darwin":
        return tag.startswith("macosx") and tag.endswith(arch)
    return "linux" in tag and tag.endswith("aarch64" if arch == "arm64" else "x86_64")


def repository_package():
    """``deftnet_addon`` from this repository, not registered: only the submodules a script
    asks for are imported."""
    import _repo  # noqa: F401  (puts the repository root on sys.path)
    return importlib.import_module("deftnet_addon")


def submodule(package, name: str):
    """``package.<name>`` imported, e.g. ``submodule(pkg, "blender.pipeline")``."""
    return importlib.import_module(f"{package.__name__}.{name}")


def user_errors(package) -> tuple:
    """The exception types a script reports in one line: InputError and the package's
    ``DeftNetError`` (the installed extension's own class when that is the package used)."""
    return (InputError, submodule(package, "core.errors").DeftNetError)
