"""Sidebar panels in the 3D View tab "DeFT-Net"."""
import bpy
import numpy as np

from ..core.contacts import DOUBTFUL_BELOW
from . import ghosts, markers, nla_time


class _ContactList:
    """Contact markers of foot ``side`` of the active action: jump-to, confidence, delete."""
    side = "R"

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        confidence = markers.get_confidence(data, self.side).get(item.frame)
        doubtful = confidence is not None and confidence < DOUBTFUL_BELOW
        at = nla_time.action_to_scene_frame(context.active_object, item.frame)
        row = layout.row(align=True)
        row.operator("deftnet.jump_to_contact", text=f"Frame {at:g}",
                     icon='ERROR' if doubtful else 'MARKER_HLT', emboss=False).frame = item.frame
        row.label(text="hand" if confidence is None else f"{confidence:.2f}")
        remove = row.operator("deftnet.remove_contact", text="", icon='X', emboss=False)
        remove.frame, remove.side = item.frame, self.side

    def filter_items(self, context, data, propname):
        items = getattr(data, propname)
        flags = [self.bitflag_filter_item if markers.is_contact(m, self.side) else 0
                 for m in items]
        order = bpy.types.UI_UL_list.sort_items_helper(
            [(i, m.frame) for i, m in enumerate(items)], key=lambda t: t[1])
        return flags, order


class DEFTNET_UL_contacts(_ContactList, bpy.types.UIList):
    """Right-foot contact markers of the active action."""
    side = "R"


class DEFTNET_UL_left_contacts(_ContactList, bpy.types.UIList):
    """Left-foot contact markers of the active action."""
    side = "L"


def _cycles_label(layout, frames):
    if len(frames) >= 2:
        cycles = np.diff(frames)
        layout.label(text=f"{len(cycles)} cycles, {cycles.min()}-{cycles.max()} frames "
                          f"(median {np.median(cycles):g})")


class _DeftNetPanel:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = "DeFT-Net"


def _action(context):
    obj = context.active_object
    if obj is None or obj.type != 'ARMATURE' or obj.animation_data is None:
        return None
    return obj.animation_data.action


class DEFTNET_PT_contacts(_DeftNetPanel, bpy.types.Panel):
    bl_label = "Foot Contacts"

    def draw(self, context):
        layout = self.layout
        obj = context.active_object
        if obj is None or obj.type != 'ARMATURE':
            layout.label(text="Select an armature", icon='INFO')
            return
        action = _action(context)
        layout.label(text=action.name if action else "No active action", icon='ACTION')
        if nla_time.is_tweaking(obj):
            layout.label(text="Tweaking its NLA strip: rows show scene frames", icon='NLA')
        row = layout.row(align=True)
        row.operator("deftnet.detect_contacts", icon='VIEWZOOM')
        row.operator("deftnet.mark_contact", icon='MARKER_HLT')
        if action is None:
            return
        layout.label(text="Right foot (retiming anchors)")
        layout.template_list("DEFTNET_UL_contacts", "", action, "pose_markers",
                             context.scene.deftnet, "contact_index", rows=4)
        _cycles_label(layout, markers.get_contacts(action, "R"))
        left = markers.get_contacts(action, "L")
        if len(left):
            layout.label(text="Left foot")
            layout.template_list("DEFTNET_UL_left_contacts", "", action, "pose_markers",
                                 context.scene.deftnet, "left_contact_index", rows=3)
            _cycles_label(layout, left)
        layout.operator("deftnet.clear_contacts", icon='TRASH')


class DEFTNET_UL_mapping(bpy.types.UIList):
    """The armature's rig mapping: canonical joint, bone picker, confidence, guesses marked."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        split = row.split(factor=0.32, align=True)
        split.label(text=item.joint, icon='ERROR' if item.guessed else 'BONE_DATA')
        split.prop_search(item, "bone", context.active_object.data, "bones", text="")
        row.label(text=f"{100 * item.confidence:.0f}%")


class DEFTNET_PT_mapping(_DeftNetPanel, bpy.types.Panel):
    bl_label = "Rig Mapping"
    bl_parent_id = "DEFTNET_PT_contacts"
    bl_options = {'DEFAULT_CLOSED'}

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        return obj is not None and obj.type == 'ARMATURE'

    def draw(self, context):
        layout = self.layout
        settings = context.active_object.deftnet
        row = layout.row(align=True)
        row.operator("deftnet.auto_map", icon='ARMATURE_DATA')
        row.operator("deftnet.load_mapping", text="", icon='IMPORT')
        row.operator("deftnet.save_mapping", text="", icon='EXPORT')
        if not len(settings.mapping):
            layout.label(text="Not mapped yet: found automatically when used", icon='INFO')
            return
        guessed = sum(item.guessed for item in settings.mapping)
        layout.label(text=f"Confidence: {settings.mapping_confidence}"
                          + (f", {guessed} guessed" if guessed else ""),
                     icon='ERROR' if guessed else 'CHECKMARK')
        layout.template_list("DEFTNET_UL_mapping", "", settings, "mapping", settings,
                             "mapping_index", rows=6)


class DEFTNET_PT_retime(_DeftNetPanel, bpy.types.Panel):
    bl_label = "Periodic Retime"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.deftnet
        layout.use_property_split = True
        layout.use_property_decorate = False
        layout.prop(settings, "period_mode")
        if settings.period_mode == 'FRAMES':
            layout.prop(settings, "period")
        elif settings.period_mode == 'BPM':
            layout.prop(settings, "bpm")
            layout.prop(settings, "beats_per_cycle")
            fps = context.scene.render.fps / context.scene.render.fps_base
            if settings.bpm > 0:
                layout.label(text=f"= {settings.beats_per_cycle * 60 * fps / settings.bpm:.3f} "
                                  f"frames per cycle at {fps:g} fps")
        layout.prop(settings, "in_place")
        layout.prop(settings, "loop")
        layout.operator("deftnet.retime", icon='FILE_REFRESH')


def _row_toggle(layout, settings, row, label):
    line = layout.row(align=True)
    line.prop(settings, f"show_{row}", text=label, toggle=True)
    line.prop(settings, f"color_{row}", text="")


class DEFTNET_PT_ghosts(_DeftNetPanel, bpy.types.Panel):
    """Show, bake and choose the prediction ghosts; the header switches them on and off."""
    bl_label = "Prediction Ghosts"

    def draw_header(self, context):
        self.layout.prop(context.scene.deftnet.ghosts, "enabled", text="")

    def draw(self, context):
        layout = self.layout
        settings = context.scene.deftnet.ghosts
        target = settings.armature if settings.enabled else None
        row = layout.row(align=True)
        row.operator("deftnet.show_ghosts", icon='GHOST_ENABLED')
        row.operator("deftnet.clear_ghosts", text="", icon='GHOST_DISABLED')
        if target is not None:
            layout.label(text=f"Following {target.name}", icon='ARMATURE_DATA')
        col = layout.column(align=True)
        _row_toggle(col, settings, "deftnet", "DeFT-Net")
        _row_toggle(col, settings, "histrep", "HistRep")
        _row_toggle(col, settings, "ground_truth", "Real Future")
        data = ghosts.readout().get("data")
        row = layout.row(align=True)
        row.operator("deftnet.bake_predictions", icon='RENDER_ANIMATION')
        if target is not None and data is not None:
            done = [data.baked_fraction(m) for m in ghosts.MODELS if m in data.baked]
            if done:
                row.label(text=f"{100 * min(done):.0f}% baked")
        layout.prop(settings, "bake_on_show")


class _GhostsSubPanel(_DeftNetPanel):
    bl_parent_id = "DEFTNET_PT_ghosts"
    bl_options = {'DEFAULT_CLOSED'}


class DEFTNET_PT_ghosts_display(_GhostsSubPanel, bpy.types.Panel):
    """How far ahead the ghosts reach and how they are drawn."""
    bl_label = "Display"

    def draw(self, context):
        layout = self.layout
        layout.use_property_split = True
        layout.use_property_decorate = False
        settings = context.scene.deftnet.ghosts
        col = layout.column(align=True)
        col.prop(settings, "horizon")
        col.prop(settings, "spacing")
        col = layout.column(align=True)
        col.prop(settings, "fade")
        col.prop(settings, "thickness")
        col.prop(settings, "spread")


class DEFTNET_PT_ghosts_accuracy(_GhostsSubPanel, bpy.types.Panel):
    """Each model's error against the real motion at the current frame, and the gait period."""
    bl_label = "Accuracy"

    def draw(self, context):
        settings = context.scene.deftnet.ghosts
        state = ghosts.readout()
        if not settings.enabled or settings.armature is None or state.get("frame") is None:
            self.layout.label(text="Show ghosts to compare them with the real motion",
                              icon='INFO')
            return
        _draw_readout(self.layout, state, state.get("data"))


def _draw_readout(layout, state, data):
    """The MPJPE of each model at each ghost, the rows' messages and the gait period."""
    box = layout.box()
    box.label(text=f"Frame {state['frame']}: error vs real motion (MPJPE, mm)",
              icon='DRIVER_DISTANCE')
    offsets = state.get("offsets", [])
    if data is not None and offsets:
        secs = "  ".join(f"{k / data.model_fps:.2f}" for k in offsets)
        box.label(text=f"Seconds ahead:  {secs}")
    for model, errs in state.get("errors", {}).items():
        values = "  ".join("-" if not np.isfinite(e) else f"{e:.0f}" for e in errs)
        box.label(text=f"{ghosts.ROW_LABELS[model]}:  {values}")
    for row, msg in state.get("messages", {}).items():
        box.label(text=f"{ghosts.ROW_LABELS.get(row, 'Ghosts')}: {msg}", icon='INFO')
    if data is not None and data.period is not None:
        box.label(text=f"Gait period {data.period:.1f} frames ({data.period_source})")
    elif data is not None and data.period_error:
        box.label(text=data.period_error, icon='ERROR')


class DEFTNET_PT_grid(_DeftNetPanel, bpy.types.Panel):
    bl_label = "Comparison Grid"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context):
        layout = self.layout
        op = layout.operator("deftnet.render_grid", text="Methods Grid", icon='RENDER_STILL')
        op.rows = "ground_truth,histrep,deftnet"
        op = layout.operator("deftnet.render_grid", text="Original vs Re-timed",
                             icon='RENDER_STILL')
        op.rows = "original,retimed"


classes = (DEFTNET_UL_contacts, DEFTNET_UL_left_contacts, DEFTNET_PT_contacts,
           DEFTNET_UL_mapping, DEFTNET_PT_mapping, DEFTNET_PT_retime, DEFTNET_PT_ghosts,
           DEFTNET_PT_ghosts_display, DEFTNET_PT_ghosts_accuracy, DEFTNET_PT_grid)
register, unregister = bpy.utils.register_classes_factory(classes)
