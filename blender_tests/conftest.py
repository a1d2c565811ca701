"""Test session set-up.

In background Blender (a Python with the bpy wheel, as CI runs it): build the real extension
zip, install it into a temporary Blender user folder and enable it; every test then talks to the
*installed* package. In a plain Python without bpy (numpy, onnxruntime and pytest suffice):
only the pure-core modules ``test_*_core.py`` are collected, against the repository's package,
and run in seconds."""
import glob
import importlib.util
import os
import subprocess
import sys

import pytest

HERE = os.path.dirname(os.path.abspath(__file__))
IN_BLENDER = importlib.util.find_spec("bpy") is not None
if not IN_BLENDER:
    collect_ignore = [name for name in os.listdir(HERE)
                      if name.startswith("test_") and name.endswith(".py")
                      and not name.endswith("_core.py")]
else:
    sys.path.insert(0, os.path.join(os.path.dirname(HERE), "scripts"))
    import _bpy_env
    USER_DIR = _bpy_env.temporary_user_folder()           # before bpy: never touch ~/.config
    import bpy
    import addon_utils  # importable once bpy has set up its paths

sys.path.insert(0, HERE)
from helpers import PKG, ROOT  # noqa: E402


def _install_extension():
    dist = os.path.join(USER_DIR, "dist")
    subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "dev", "build_extension.py"),
                    "--output-dir", dist], check=True, stdout=subprocess.DEVNULL)
    (zip_path,) = glob.glob(os.path.join(dist, "deftnet-*.zip"))
    result = bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True)
    assert result == {'FINISHED'}, result
    assert addon_utils.check(PKG)[1], "extension did not enable"
    return zip_path


EXTENSION_ZIP = _install_extension() if IN_BLENDER else None


@pytest.fixture(scope="session")
def extension_zip():
    """Path of the built extension zip that this session installed."""
    return EXTENSION_ZIP


@pytest.fixture
def empty_scene():
    """A fresh empty file (keeps the installed extension enabled)."""
    bpy.ops.wm.read_homefile(use_empty=True)
    return bpy.context.scene


_exit_status = {"code": 0}


def pytest_sessionfinish(session, exitstatus):
    _exit_status["code"] = int(exitstatus)


def pytest_unconfigure(config):
    """Leave without Blender's interpreter teardown: the bpy 4.2 wheel segfaults at exit once
    any Python operator has been registered (even a trivial one, with no add-on involved), which
    would turn a green run into exit 139. The report is already printed; keep pytest's status.
    The temporary user folder (with the installed extension) and Blender's session folder
    are removed first."""
    if not IN_BLENDER:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    _bpy_env.discard_temporary()
    os._exit(_exit_status["code"])
