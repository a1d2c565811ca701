"""Settings stored on the scene (retiming, ghosts) and on armature objects (rig mapping)."""
import bpy

from ..core.preview import ROW_COLORS
from ..core.retime import PERIOD_MODES

PERIOD_MODE_ITEMS = (
    ('MEDIAN', "Median Cycle", "Use the median contact-to-contact cycle of the source"),
    ('FRAMES', "Frames", "Use a period typed in frames"),
    ('BPM', "Tempo", "Derive the period from a music tempo at the scene's frame rate"),
)
assert tuple(i[0] for i in PERIOD_MODE_ITEMS) == PERIOD_MODES


def _bone_edited(self, context):
    self.confidence, self.guessed = 1.0, False
    self.id_data.deftnet.mapping_confidence = "edited"


class DeftNetJointBone(bpy.types.PropertyGroup):
    """One row of an armature's rig mapping: the bone of one canonical joint."""
    joint: bpy.props.StringProperty(name="Joint", description="Canonical joint")
    bone: bpy.props.StringProperty(
        name="Bone", update=_bone_edited,
        description="Bone whose head is this joint; empty finds it from the rig's structure")
    confidence: bpy.props.FloatProperty(name="Confidence", min=0.0, max=1.0, subtype='FACTOR',
                                        description="How sure the automatic mapping was")
    guessed: bpy.props.BoolProperty(name="Guessed",
                                    description="Filled without the rig's structure to back it")


class DeftNetObjectSettings(bpy.types.PropertyGroup):
    mapping: bpy.props.CollectionProperty(type=DeftNetJointBone)
    mapping_index: bpy.props.IntProperty(name="Active Joint", default=0, min=0)
    mapping_confidence: bpy.props.StringProperty(
        name="Mapping Confidence", default="",
        description="high, medium or low (found automatically), preset or edited")


def _ghosts_changed(self, context):
    from . import ghosts
    ghosts.settings_changed(context.scene)


def _ghosts_toggled(self, context):
    """Header toggle: hide the ghosts (they stop following the playhead) or bring them back
    up to date with the current frame."""
    from . import ghosts
    coll = ghosts.collection(self.id_data, create=False)
    if coll is not None and coll.hide_viewport == self.enabled:
        coll.hide_viewport = coll.hide_render = not self.enabled
    ghosts.settings_changed(self.id_data)


def _is_armature(self, obj):
    return obj.type == 'ARMATURE'


def _color(name, default, description):
    return bpy.props.FloatVectorProperty(
        name=name, subtype='COLOR', size=3, min=0.0, max=1.0, default=default,
        description=description, update=_ghosts_changed)


class DeftNetGhostSettings(bpy.types.PropertyGroup):
    enabled: bpy.props.BoolProperty(
        name="Ghosts On", default=False, update=_ghosts_toggled,
        description="Ghosts follow the playhead; off hides them (Show Ghosts sets it, Clear "
                    "Ghosts clears it)")
    armature: bpy.props.PointerProperty(
        name="Armature", type=bpy.types.Object, poll=_is_armature,
        description="Armature whose action the ghosts predict")
    show_deftnet: bpy.props.BoolProperty(name="DeFT-Net", default=True, update=_ghosts_changed,
                                         description="Show DeFT-Net's predicted future")
    show_histrep: bpy.props.BoolProperty(name="HistRep", default=True, update=_ghosts_changed,
                                         description="Show the HistRep baseline's predicted future")
    show_ground_truth: bpy.props.BoolProperty(name="Truth", default=True, update=_ghosts_changed,
                                       description="Show the action's real future poses")
    horizon: bpy.props.IntProperty(
        name="Horizon", default=24, min=1, max=25, update=_ghosts_changed,
        description="Furthest ghost, in model frames at 25 fps (25 = 1 second)")
    spacing: bpy.props.IntProperty(
        name="Spacing", default=4, min=1, max=25, update=_ghosts_changed,
        description="Model frames (25 fps) between two ghosts")
    fade: bpy.props.FloatProperty(
        name="Fade", default=0.6, min=0.0, max=1.0, subtype='FACTOR', update=_ghosts_changed,
        description="How much lighter and more transparent the furthest ghost is")
    thickness: bpy.props.FloatProperty(
        name="Thickness", default=0.012, min=0.001, max=0.1, precision=3,
        update=_ghosts_changed, description="Stick radius as a fraction of the figure's height")
    spread: bpy.props.FloatProperty(
        name="Spread", default=0.0, min=0.0, soft_max=1.0, subtype='FACTOR',
        update=_ghosts_changed,
        description="Move DeFT-Net's ghosts to the figure's left and HistRep's to its right, by "
                    "this fraction of its height, to see them side by side (0: where predicted)")
    bake_on_show: bpy.props.BoolProperty(
        name="Bake on Show", default=True,
        description="Show Ghosts also bakes the whole action's predictions when it is short "
                    "(at most 1000 frames), so scrubbing never waits for a prediction")
    color_deftnet: _color("DeFT-Net Colour", ROW_COLORS["deftnet"], "Colour of DeFT-Net's ghosts")
    color_histrep: _color("HistRep Colour", ROW_COLORS["histrep"], "Colour of HistRep's ghosts")
    color_ground_truth: _color("Truth Colour", ROW_COLORS["ground_truth"],
                               "Colour of the real future")


class RetimeSettings:
    """The periodic-retime settings, declared once: the scene's panel settings and the
    ``deftnet.retime`` operator (whose invoke takes the scene's values) both inherit them."""
    period_mode: bpy.props.EnumProperty(name="Period", items=PERIOD_MODE_ITEMS, default='MEDIAN',
                                        description="Where the period of the cycles comes from")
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

    def retime_settings(self) -> dict:
        """``{name: value}`` of the retime settings (the keywords of ``pipeline.retime``)."""
        return {name: getattr(self, name) for name in RetimeSettings.__annotations__}


class DeftNetSceneSettings(RetimeSettings, bpy.types.PropertyGroup):
    contact_index: bpy.props.IntProperty(name="Active Contact", default=0, min=0)
    left_contact_index: bpy.props.IntProperty(name="Active Left Contact", default=0, min=0)
    ghosts: bpy.props.PointerProperty(type=DeftNetGhostSettings)


classes = (DeftNetJointBone, DeftNetObjectSettings, DeftNetGhostSettings, DeftNetSceneSettings)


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
