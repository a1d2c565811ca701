"""Settings stored on the scene (retiming) and on armature objects (foot bone)."""
import bpy

from ..core.retime import PERIOD_MODES

PERIOD_MODE_ITEMS = (
    ('MEDIAN', "Median Cycle", "Use the median contact-to-contact cycle of the source"),
    ('FRAMES', "Frames", "Use a period typed in frames"),
    ('BPM', "Tempo", "Derive the period from a music tempo at the scene's frame rate"),
)
assert tuple(i[0] for i in PERIOD_MODE_ITEMS) == PERIOD_MODES


class DeftNetObjectSettings(bpy.types.PropertyGroup):
    foot_bone: bpy.props.StringProperty(
        name="Right Foot", default="",
        description="Right foot (ankle) bone; empty finds it by name on common rigs")


class DeftNetSceneSettings(bpy.types.PropertyGroup):
    period_mode: bpy.props.EnumProperty(name="Period", items=PERIOD_MODE_ITEMS, default='MEDIAN')
    period: bpy.props.FloatProperty(name="Frames", default=30.0, soft_min=2.0, precision=2,
                                    description="Frames per contact-to-contact cycle")
    bpm: bpy.props.FloatProperty(name="BPM", default=120.0, soft_min=1.0, precision=2,
                                 description="Music tempo in beats per minute")
    beats_per_cycle: bpy.props.FloatProperty(
        name="Beats per Cycle", default=2.0, soft_min=0.5, precision=2,
        description="Beats in one right-to-right cycle (two steps are usually two beats)")
    in_place: bpy.props.BoolProperty(name="In Place", default=False,
                                     description="Remove the root's forward progress")
    loop: bpy.props.BoolProperty(name="Seamless Loop", default=False,
                                 description="Blend the end into the start and make the action cyclic")
    contact_index: bpy.props.IntProperty(name="Active Contact", default=0, min=0)


classes = (DeftNetObjectSettings, DeftNetSceneSettings)


def register():
    for cls in classes:
        bpy.utils.register_class(cls)
    bpy.types.Object.deftnet = bpy.props.PointerProperty(type=DeftNetObjectSettings)
    bpy.types.Scene.deftnet = bpy.props.PointerProperty(type=DeftNetSceneSettings)


def unregister():
    del bpy.types.Scene.deftnet
    del bpy.types.Object.deftnet
    for cls in reversed(classes):
        bpy.utils.unregister_class(cls)
