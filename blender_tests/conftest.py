"""Test session set-up: build the real extension zip, install it into a temporary Blender
user folder and enable it; every test then talks to the *installed* package."""
import glob
import os
import subprocess
import sys
import tempfile

USER_DIR = tempfile.mkdtemp(prefix="deftnet_user_")
os.environ["BLENDER_USER_RESOURCES"] = USER_DIR       # before bpy: never touch ~/.config

import bpy  # noqa: E402
import addon_utils  # noqa: E402  (importable once bpy has set up its paths)
import pytest  # noqa: E402

sys.path.insert(0, os.path.dirname(os.path.abspath(__file__)))
from helpers import PKG, ROOT  # noqa: E402


def _install_extension():
    dist = os.path.join(USER_DIR, "dist")
    subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "build_extension.py"),
                    "--output-dir", dist], check=True, stdout=subprocess.DEVNULL)
    (zip_path,) = glob.glob(os.path.join(dist, "deftnet-*.zip"))
    result = bpy.ops.extensions.package_install_files(
        filepath=zip_path, repo="user_default", enable_on_install=True)
    assert result == {'FINISHED'}, result
    assert addon_utils.check(PKG)[1], "extension did not enable"
    return zip_path


EXTENSION_ZIP = _install_extension()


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
    would turn a green run into exit 139. The report is already printed; keep pytest's status."""
    sys.stdout.flush()
    sys.stderr.flush()
    os._exit(_exit_status["code"])
