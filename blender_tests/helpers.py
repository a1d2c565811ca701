"""Shared helpers of the test suite: the installed package, data locations, scene set-up.
(``bpy`` is imported where a helper needs it: the pure-core modules also run without Blender.)"""
import importlib
import importlib.util
import json
import os
import re
import sys
import types

import numpy as np

ROOT = os.path.dirname(os.path.dirname(os.path.abspath(__file__)))
# the installed extension in Blender; the repository's package in a plain Python (pure core only)
PKG = "bl_ext.user_default.deftnet" if importlib.util.find_spec("bpy") else "deftnet_addon"
if ROOT not in sys.path:
    sys.path.append(ROOT)
SAMPLE_RIGS = os.path.join(ROOT, "sample_rigs")
with open(os.path.join(SAMPLE_RIGS, "contacts.json")) as _fh:
    SAMPLE_RIG_INFO = json.load(_fh)    # {file: armature, action, fps, frame_range, contacts...}
MOCAP = os.environ.get("DEFTNET_MOCAP",
                       os.path.join(os.path.dirname(ROOT), "shared", "data", "mocap"))

# CMU's original joint names in place of the Reallusion ones of the shared CMU clips
CMU_ORIGINAL = {"CC_Base_Hip": "Hips", "CC_Base_Pelvis": "Pelvis", "CC_Base_Waist": "lowerback",
                "CC_Base_Spine01": "Chest", "CC_Base_Spine02": "Chest2",
                "CC_Base_NeckTwist01": "lowerneck", "CC_Base_NeckTwist02": "Neck",
                "CC_Base_Head": "Head"}
for _s, _side in (("L", "Left"), ("R", "Right")):
    for _cc, _cmu in (("Thigh", "Hip"), ("Calf", "Knee"), ("Foot", "Ankle"), ("ToeBase", "Toe"),
                      ("Clavicle", "Collar"), ("Upperarm", "Shoulder"), ("Forearm", "Elbow"),
                      ("Hand", "Wrist")):
        CMU_ORIGINAL[f"CC_Base_{_s}_{_cc}"] = _side + _cmu


def write_cmu_original_bvh(source, path):
    """Copy of the shared CMU clip ``source`` with its joints renamed to CMU's original names."""
    with open(source) as fh:
        text = fh.read()
    head, _, motion = text.partition("MOTION")
    for old, new in CMU_ORIGINAL.items():
        head = re.sub(rf"(ROOT|JOINT) {old}\b", rf"\1 {new}", head)
    path.write_text(head + "MOTION" + motion)
    return path


def same_rotation(a, b, atol=1e-6):
    """Whether quaternion arrays ``a`` and ``b`` give the same rotations (q and -q are one)."""
    return np.all(np.minimum(np.abs(a - b).max(-1), np.abs(a + b).max(-1)) < atol)


def installed(name=""):
    """A module of the installed extension, e.g. ``installed("core.retime")``."""
    return importlib.import_module(f"{PKG}.{name}" if name else PKG)


def repository(name):
    """A module of the repository's ``deftnet_addon`` (not installed), e.g. the training- and
    evaluation-only ``repository("core.mocap")`` that the extension zip leaves out."""
    return importlib.import_module(f"deftnet_addon.{name}")


def import_bvh(path):
    """Import a BVH with Blender's importer into the current scene; return the armature."""
    import bpy
    bpy.ops.import_anim.bvh(filepath=path, update_scene_fps=True, update_scene_duration=True)
    return bpy.context.active_object


def activate(obj):
    """Make ``obj`` the only selected, active object."""
    import bpy
    for other in bpy.context.view_layer.objects:
        other.select_set(False)
    obj.select_set(True)
    bpy.context.view_layer.objects.active = obj


def open_sample_rig(name):
    """Open ``sample_rigs/<name>``, its armature the only selected, active object;
    ``(armature, action, info)``."""
    import bpy
    bpy.ops.wm.open_mainfile(filepath=os.path.join(SAMPLE_RIGS, name), load_ui=False)
    info = SAMPLE_RIG_INFO[name]
    obj = bpy.data.objects[info["armature"]]
    activate(obj)
    action = obj.animation_data.action
    assert action.name == info["action"]
    assert installed("blender.anim_io").scene_fps(bpy.context.scene) == info["fps"]
    return obj, action, info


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
    """Records what a panel or list draws (enough of UILayout for our panels). Child layouts
    inherit the property split and decorate flags as Blender's do; a property drawn split
    with its decorator column left on (Blender's default) fails the draw."""

    def __init__(self, log, split=False, decorate=True):
        self.log = log
        self.use_property_split = split
        self.use_property_decorate = decorate
        self.active = self.enabled = True

    def _child(self, *args, **kwargs):
        return RecordingLayout(self.log, self.use_property_split, self.use_property_decorate)

    row = column = box = split = _child

    def prop(self, data, name, **kwargs):
        assert hasattr(data, name), name
        assert not (self.use_property_split and self.use_property_decorate), \
            f"{name} drawn with property split but use_property_decorate left on"
        self.log.append(("prop", name))

    def prop_search(self, data, name, search_data, search_name, **kwargs):
        assert hasattr(data, name) and hasattr(search_data, search_name), name
        self.log.append(("prop", name))

    def label(self, text="", **kwargs):
        self.log.append(("label", text))

    def operator(self, idname, **kwargs):
        import bpy
        module, name = idname.split(".")
        assert hasattr(getattr(bpy.ops, module), name), idname
        self.log.append(("operator", idname, kwargs.get("icon"), kwargs.get("text")))
        return type("Props", (), {})()

    def template_list(self, list_type, list_id, data, name, active_data, active_name, **kwargs):
        import bpy
        assert hasattr(bpy.types, list_type) and hasattr(active_data, active_name), list_type
        self.log.append(("list", list_type))


def draw_panel(idname, context=None, part="draw"):
    """What registered panel ``idname`` draws (``part`` 'draw' or 'draw_header') as
    :class:`RecordingLayout` records it; ``[]`` for a panel without that part."""
    import bpy
    cls = getattr(bpy.types, idname)
    log = []
    method = getattr(cls, part, None)
    if method is not None:
        method(types.SimpleNamespace(layout=RecordingLayout(log)), context or bpy.context)
    return log


def panel_tree(category):
    """``{panel idname: [sub-panel idnames]}`` of the registered sidebar panels of tab
    ``category`` (top-level panels and every sub-panel as keys)."""
    import bpy
    panels = [cls for cls in bpy.types.Panel.__subclasses__()
              if getattr(cls, "bl_category", None) == category
              and getattr(bpy.types, cls.__name__, None) is cls]          # registered now
    tree = {cls.__name__: [] for cls in panels}
    for cls in panels:
        parent = getattr(cls, "bl_parent_id", "")
        if parent:
            tree.setdefault(parent, []).append(cls.__name__)
    return tree


def load_script(name):
    """``scripts/<name>.py`` (e.g. ``"batch_retime"``, ``"dev/evaluate_contacts"``) imported
    as a module (its ``main`` can be called in-process)."""
    spec = importlib.util.spec_from_file_location(f"deftnet_{os.path.basename(name)}",
                                                  os.path.join(ROOT, "scripts", f"{name}.py"))
    module = importlib.util.module_from_spec(spec)
    if os.path.join(ROOT, "scripts") not in sys.path:
        sys.path.insert(0, os.path.join(ROOT, "scripts"))
    spec.loader.exec_module(module)
    return module

