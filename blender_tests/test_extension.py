"""The built and installed extension itself: manifest, bundled wheels, registration."""
import os
import sys
import zipfile

import addon_utils
import bpy
import pytest

from helpers import PKG, ROOT, installed, load_script


def test_zip_bundles_onnxruntime_for_both_pythons_and_no_numpy(extension_zip):
    names = zipfile.ZipFile(extension_zip).namelist()
    wheels = [n for n in names if n.endswith(".whl")]
    assert any("cp311" in w for w in wheels) and any("cp313" in w for w in wheels)
    assert all(os.path.basename(w).startswith("onnxruntime-") for w in wheels)
    for model in ("models/deftnet.onnx", "models/histrep.onnx", "models/MODEL_CARD.md"):
        assert model in names
    assert not any("__pycache__" in n for n in names)
    manifest = zipfile.ZipFile(extension_zip).read("blender_manifest.toml").decode()
    assert 'license = ["SPDX:GPL-3.0-or-later"]' in manifest


def test_zip_leaves_out_training_and_evaluation_files_and_every_shipped_module_imports(
        extension_zip):
    build = load_script("dev/build_extension")
    names = zipfile.ZipFile(extension_zip).namelist()
    for module in build.NOT_SHIPPED_MODULES:
        assert f"core/{module}.py" not in names
        assert os.path.isfile(os.path.join(ROOT, "deftnet_addon", "core", f"{module}.py"))
    assert not [n for n in names if os.path.basename(n).startswith("evaluation")]
    modules = [n[:-3].replace("/", ".") for n in names if n.endswith(".py")]
    for module in modules:                      # nothing shipped needs a left-out module
        installed("" if module == "__init__" else module.removesuffix(".__init__"))


def test_build_refuses_a_shipped_module_that_imports_a_left_out_one(tmp_path):
    build = load_script("dev/build_extension")
    (tmp_path / "core").mkdir()
    (tmp_path / "core" / "mocap.py").write_text("")
    (tmp_path / "core" / "uses.py").write_text("from . import features, mocap\n")
    with pytest.raises(SystemExit, match="core/uses.py imports a module that is not shipped"):
        build._leave_out_unshipped(str(tmp_path))
    assert not (tmp_path / "core" / "mocap.py").exists()
    (tmp_path / "core" / "uses.py").write_text("from .h36m_layout import JOINTS\n")
    build._leave_out_unshipped(str(tmp_path))


def test_onnxruntime_comes_from_the_extension_wheel():
    import onnxruntime
    assert onnxruntime.__version__ == "1.32.0"
    local = os.path.join(bpy.utils.user_resource('EXTENSIONS'), ".local")
    assert os.path.realpath(onnxruntime.__file__).startswith(os.path.realpath(local))
    assert "numpy" not in os.listdir(os.path.dirname(os.path.dirname(onnxruntime.__file__)))


def test_preferences_are_keyed_by_the_package():
    prefs = bpy.context.preferences.addons[PKG].preferences
    assert prefs.threads >= 1
    assert installed("preferences").ADDON_ID == PKG


def test_unregister_removes_every_class_and_property_then_register_restores():
    assert hasattr(bpy.types, "DEFTNET_OT_retime") and hasattr(bpy.types.Scene, "deftnet")
    addon_utils.disable(PKG)
    try:
        assert not hasattr(bpy.types, "DEFTNET_OT_retime")
        assert not hasattr(bpy.types, "DEFTNET_PT_contacts")
        assert not hasattr(bpy.types.Scene, "deftnet")
        assert not hasattr(bpy.types.Object, "deftnet")
    finally:
        addon_utils.enable(PKG, default_set=True)
    assert hasattr(bpy.types, "DEFTNET_OT_retime") and hasattr(bpy.types.Scene, "deftnet")
    assert PKG in sys.modules
