"""Shared helpers of the test suite: the installed package, data locations, scene set-up."""
import importlib
import os

import bpy
import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
PKG = "bl_ext.user_default.deftnet"
SAMPLE_RIGS = os.path.join(ROOT, "sample_rigs")
MOCAP = os.environ.get("DEFTNET_MOCAP",
                       os.path.join(os.path.dirname(ROOT), "shared", "data", "mocap"))


def installed(name=""):
    """A module of the installed extension, e.g. ``installed("core.retime")``."""
    return importlib.import_module(f"{PKG}.{name}" if name else PKG)


def import_bvh(path):
    """Import a BVH with Blender's importer into the current scene; return the armature."""
    bpy.ops.import_anim.bvh(filepath=path, update_scene_fps=True, update_scene_duration=True)
    return bpy.context.active_object


def activate(obj):
    """Make ``obj`` the only selected, active object."""
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


def action_keys(action, obj):
    """Bytes of every key of every F-curve of ``action`` for ``obj``: bit-exact snapshots."""
    anim_io = installed("blender.anim_io")
    out = {}
    for fc in anim_io.action_fcurves(action, obj):
        co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        out[(fc.data_path, fc.array_index)] = co.tobytes()
    return out


class RecordingLayout:
    """Records what a panel or list draws (enough of UILayout for our panels)."""

    def __init__(self, log):
        self.log = log
        self.use_property_split = False

    def _child(self, *args, **kwargs):
        return RecordingLayout(self.log)

    row = column = box = split = _child

    def prop(self, data, name, **kwargs):
        assert hasattr(data, name), name
        self.log.append(("prop", name))

    def prop_search(self, data, name, search_data, search_name, **kwargs):
        assert hasattr(data, name) and hasattr(search_data, search_name), name
        self.log.append(("prop", name))

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def operator(self, idname, **kwargs):
        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name), idname
        self.log.append(("operator", idname, kwargs.get("icon")))
        return type("Props", (), {})()

    def template_list(self, list_type, list_id, data, name, active_data, active_name, **kwargs):
        assert hasattr(bpy.types, list_type) and hasattr(active_data, active_name), list_type
        self.log.append(("list", list_type))
