"""Sidebar panels in the 3D View tab "DeFT-Net"."""
import bpy
import numpy as np

from . import markers


class DEFTNET_UL_contacts(bpy.types.UIList):
    """Right-foot contact markers of the active action, with jump-to and delete."""

    def draw_item(self, context, layout, data, item, icon, active_data, active_propname, index):
        row = layout.row(align=True)
        row.operator("deftnet.jump_to_contact", text=f"Frame {item.frame}",
                     icon='MARKER_HLT', emboss=False).frame = item.frame
        row.operator("deftnet.remove_contact", text="", icon='X', emboss=False).frame = item.frame

    def filter_items(self, context, data, propname):
        items = getattr(data, propname)
        flags = [self.bitflag_filter_item if markers.is_contact(m) else 0 for m in items]
        order = bpy.types.UI_UL_list.sort_items_helper(
            [(i, m.frame) for i, m in enumerate(items)], key=lambda t: t[1])
        return flags, order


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
        layout.prop_search(obj.deftnet, "foot_bone", obj.data, "bones", text="Right Foot")
        row = layout.row(align=True)
        row.operator("deftnet.detect_contacts", icon='VIEWZOOM')
        row.operator("deftnet.mark_contact", icon='MARKER_HLT')
        if action is None:
            return
        layout.template_list("DEFTNET_UL_contacts", "", action, "pose_markers",
                             context.scene.deftnet, "contact_index", rows=4)
        frames = markers.get_contacts(action)
        if len(frames) >= 2:
            cycles = np.diff(frames)
            layout.label(text=f"{len(cycles)} cycles, {cycles.min()}-{cycles.max()} frames "
                              f"(median {np.median(cycles):g})")
        layout.operator("deftnet.clear_contacts", icon='TRASH')


class DEFTNET_PT_retime(_DeftNetPanel, bpy.types.Panel):
    bl_label = "Periodic Retime"

    def draw(self, context):
        layout = self.layout
        settings = context.scene.deftnet
        layout.use_property_split = True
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


classes = (DEFTNET_UL_contacts, DEFTNET_PT_contacts, DEFTNET_PT_retime)
register, unregister = bpy.utils.register_classes_factory(classes)
