"""Operators for the rig mapping, foot contacts and periodic retiming (thin shells over
``pipeline``)."""
import os

import bpy
import numpy as np

from ..core import rig_presets
from ..core.contacts import DOUBTFUL_BELOW, ContactError
from ..core.errors import DeftNetError
from . import anim_io, ghosts, markers, pipeline, render
from .progress import JobOperator, progress
from .properties import PERIOD_MODE_ITEMS

FOOT_ITEMS = (('R', "Right", "Right foot"), ('L', "Left", "Left foot"))

class _ArmatureOperator:
    """Shared poll and error reporting: subclasses implement ``run(context, obj)``."""

    @classmethod
    def poll(cls, context):
        obj = context.active_object
        if obj is None or obj.type != 'ARMATURE':
            cls.poll_message_set("Select an armature first")
            return False
        return True

    def execute(self, context):
        try:
            return self.run(context, context.active_object)
        except DeftNetError as err:
            self.report({'ERROR'}, str(err))
            return {'CANCELLED'}


class _ArmatureActionOperator(_ArmatureOperator):
    """Like :class:`_ArmatureOperator` for an armature's active action:
    ``run(context, obj, action)``."""

    def execute(self, context):
        try:
            obj, action = anim_io.armature_action(context.active_object)
            return self.run(context, obj, action)
        except DeftNetError as err:
            self.report({'ERROR'}, str(err))
            return {'CANCELLED'}


class DEFTNET_OT_auto_map(_ArmatureOperator, bpy.types.Operator):
    """Find the 19 canonical joints of the armature from its bone structure and names"""
    bl_idname = "deftnet.auto_map"
    bl_label = "Auto Map"
    bl_options = {'REGISTER', 'UNDO'}

    def run(self, context, obj):
        found = pipeline.auto_mapping(obj)
        pipeline.store_mapping(obj, found)
        guessed = sum(found.guessed.values())
        self.report({'INFO'} if found.overall == "high" else {'WARNING'},
                    f"Rig mapped with {found.overall} confidence"
                    + (f", {guessed} joint(s) guessed: check the table" if guessed else ""))
        return {'FINISHED'}


class _MappingFileOperator(_ArmatureOperator):
    filepath: bpy.props.StringProperty(subtype='FILE_PATH', options={'SKIP_SAVE'})
    filter_glob: bpy.props.StringProperty(default="*.json", options={'HIDDEN'})

    def invoke(self, context, event):
        if not self.filepath:
            self.filepath = os.path.join(rig_presets.SHIPPED_DIR, "") if self.loads else \
                f"{bpy.path.clean_name(context.active_object.name)}_mapping.json"
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}


class DEFTNET_OT_load_mapping(_MappingFileOperator, bpy.types.Operator):
    """Load a rig mapping preset (JSON) into the armature's mapping table"""
    bl_idname = "deftnet.load_mapping"
    bl_label = "Load Mapping"
    bl_options = {'REGISTER', 'UNDO'}
    loads = True

    def run(self, context, obj):
        name, joints = rig_presets.load_preset(bpy.path.abspath(self.filepath))
        pipeline.store_mapping(obj, rig_presets.fit_preset(joints, obj.data.bones.keys()))
        self.report({'INFO'}, f"Mapping {name!r} loaded")
        return {'FINISHED'}


class DEFTNET_OT_save_mapping(_MappingFileOperator, bpy.types.Operator):
    """Save the armature's rig mapping (joints left empty found automatically) as a JSON preset"""
    bl_idname = "deftnet.save_mapping"
    bl_label = "Save Mapping"
    loads = False

    def run(self, context, obj):
        path = bpy.path.abspath(self.filepath)
        if not path.lower().endswith(".json"):
            path += ".json"
        rig_presets.save_preset(path, pipeline.rig_mapping(obj), obj.name)
        self.report({'INFO'}, f"Mapping saved to {path}")
        return {'FINISHED'}


class DEFTNET_OT_mark_contact(_ArmatureActionOperator, bpy.types.Operator):
    """Mark the current frame as a right-foot contact (heel strike)"""
    bl_idname = "deftnet.mark_contact"
    bl_label = "Mark Contact"
    bl_options = {'REGISTER', 'UNDO'}

    def run(self, context, obj, action):
        frame = context.scene.frame_current
        first, last = anim_io.action_frame_range(action)
        if not first <= frame <= last:
            raise ContactError(f"frame {frame} is outside the action's frames {first}-{last}")
        existing = markers.get_contacts(action)
        if frame in existing:
            self.report({'WARNING'}, f"frame {frame} is already a contact")
            return {'CANCELLED'}
        markers.set_contacts(action, list(existing) + [frame])
        self.report({'INFO'}, f"contact marked at frame {frame}")
        return {'FINISHED'}


class DEFTNET_OT_remove_contact(_ArmatureActionOperator, bpy.types.Operator):
    """Remove the contact of one foot at a frame (default: the current frame)"""
    bl_idname = "deftnet.remove_contact"
    bl_label = "Remove Contact"
    bl_options = {'REGISTER', 'UNDO'}

    frame: bpy.props.IntProperty(name="Frame", default=-1,
                                 description="Contact frame to remove; -1 for the current frame")
    side: bpy.props.EnumProperty(name="Foot", items=FOOT_ITEMS, default='R')

    def run(self, context, obj, action):
        frame = context.scene.frame_current if self.frame < 0 else self.frame
        existing = list(markers.get_contacts(action, self.side))
        if frame not in existing:
            raise ContactError(f"no contact at frame {frame}")
        existing.remove(frame)
        markers.set_contacts(action, existing, self.side)
        return {'FINISHED'}


class DEFTNET_OT_clear_contacts(_ArmatureActionOperator, bpy.types.Operator):
    """Remove every foot contact (right and left) of the active action"""
    bl_idname = "deftnet.clear_contacts"
    bl_label = "Clear Contacts"
    bl_options = {'REGISTER', 'UNDO'}

    def run(self, context, obj, action):
        for side in markers.PREFIXES:
            markers.set_contacts(action, [], side)
        return {'FINISHED'}


class DEFTNET_OT_detect_contacts(_ArmatureActionOperator, bpy.types.Operator):
    """Detect the heel strikes of both feet from their trajectories and mark them"""
    bl_idname = "deftnet.detect_contacts"
    bl_label = "Detect Contacts"
    bl_options = {'REGISTER', 'UNDO'}

    def run(self, context, obj, action):
        with progress(context, label=self.bl_label):
            found = pipeline.detect_feet(obj, action)
        if len(found["R"].frames) == 0:
            raise ContactError("no right-foot contacts found; mark them by hand")
        for side in markers.PREFIXES:
            c = found.get(side)
            markers.set_contacts(action, [] if c is None else c.frames, side,
                                 confidence=None if c is None else c.confidence)
        doubtful = sum(int(np.sum(c.confidence < DOUBTFUL_BELOW)) for c in found.values())
        left = f", {len(found['L'].frames)} left" if "L" in found else ""
        self.report({'INFO'}, f"{len(found['R'].frames)} right{left} contacts detected"
                              + (f", {doubtful} doubtful" if doubtful else ""))
        return {'FINISHED'}


class DEFTNET_OT_jump_to_contact(_ArmatureActionOperator, bpy.types.Operator):
    """Set the current frame to a contact"""
    bl_idname = "deftnet.jump_to_contact"
    bl_label = "Jump to Contact"

    frame: bpy.props.IntProperty(name="Frame")

    def run(self, context, obj, action):
        context.scene.frame_set(self.frame)
        return {'FINISHED'}


class DEFTNET_OT_retime(_ArmatureActionOperator, bpy.types.Operator):
    """Resample every contact-to-contact cycle to one period into a new action"""
    bl_idname = "deftnet.retime"
    bl_label = "Make Periodic"
    bl_options = {'REGISTER', 'UNDO'}

    period_mode: bpy.props.EnumProperty(name="Period", items=PERIOD_MODE_ITEMS, default='MEDIAN')
    period: bpy.props.FloatProperty(name="Frames", default=30.0, soft_min=2.0)
    bpm: bpy.props.FloatProperty(name="BPM", default=120.0, soft_min=1.0)
    beats_per_cycle: bpy.props.FloatProperty(name="Beats per Cycle", default=2.0, soft_min=0.5)
    in_place: bpy.props.BoolProperty(name="In Place", default=False)
    loop: bpy.props.BoolProperty(name="Seamless Loop", default=False)

    def invoke(self, context, event):
        settings = context.scene.deftnet
        for name in ("period_mode", "period", "bpm", "beats_per_cycle", "in_place", "loop"):
            setattr(self, name, getattr(settings, name))
        return self.execute(context)

    def run(self, context, obj, action):
        with progress(context, label=self.bl_label) as step:
            new_action, slot, result = pipeline.retime(
                obj, action, self.period_mode, period=self.period, bpm=self.bpm,
                beats_per_cycle=self.beats_per_cycle, in_place=self.in_place, loop=self.loop,
                progress=step)
        pipeline.show_result(obj, context.scene, new_action, slot, result, self.loop)
        self.report({'INFO'}, f"{new_action.name}: {len(result.contacts) - 1} cycles of "
                              f"{result.period:.3g} frames")
        return {'FINISHED'}


class DEFTNET_OT_show_ghosts(JobOperator, _ArmatureActionOperator, bpy.types.Operator):
    """Show each model's predicted future and the real future as ghosts that follow the playhead"""
    bl_idname = "deftnet.show_ghosts"
    bl_label = "Show Ghosts"
    bl_options = {'REGISTER', 'UNDO'}      # the ghosts are scene data

    def run(self, context, obj, action):
        scene = context.scene
        ghosts.show(scene, obj)
        data = ghosts.readout(scene)["data"]
        if scene.deftnet.ghosts.bake_on_show and data is not None \
                and len(data.positions) <= ghosts.AUTO_BAKE_FRAMES:
            return self.run_job(context, ghosts.bake_job(scene, obj))   # modal under a window
        return self.finish(context, None, False)

    def finish(self, context, job, cancelled):
        """After the bake (if any): refresh the ghosts, report what they cannot show."""
        scene = context.scene
        if job is not None:
            ghosts.update(scene)
        if cancelled:
            self.report({'WARNING'}, f"Bake {job.cancelled_message().lower()}; the rest is "
                                     f"predicted as it is shown")
        state = ghosts.readout(scene)
        data = state["data"]
        if data is not None and str(data.period_source).startswith("estimated"):
            self.report({'WARNING'}, f"No right-foot contacts on {data.key.action}: DeFT-Net uses "
                                     f"a gait period of {data.period:.1f} frames "
                                     f"{data.period_source}; detect or mark contacts for a better "
                                     f"one")
        for row, msg in state["messages"].items():
            self.report({'WARNING'}, f"{ghosts.ROW_LABELS.get(row, row)}: {msg}")
        return {'FINISHED'}


class DEFTNET_OT_clear_ghosts(bpy.types.Operator):
    """Remove every prediction ghost and its collection"""
    bl_idname = "deftnet.clear_ghosts"
    bl_label = "Clear Ghosts"
    bl_options = {'REGISTER', 'UNDO'}      # the ghosts are scene data

    def execute(self, context):
        ghosts.clear(context.scene)
        return {'FINISHED'}


class DEFTNET_OT_bake_predictions(JobOperator, _ArmatureActionOperator, bpy.types.Operator):
    """Predict every frame of the action in chunks (Esc cancels), so ghosts update instantly"""
    bl_idname = "deftnet.bake_predictions"
    bl_label = "Bake Predictions"

    def run(self, context, obj, action):
        return self.run_job(context, ghosts.bake_job(context.scene, obj))   # modal under a window

    def finish(self, context, job, cancelled):
        """Refresh the ghosts with what is baked and report it."""
        if context.scene.deftnet.ghosts.enabled:
            ghosts.update(context.scene)
        if cancelled:
            self.report({'WARNING'}, job.cancelled_message())
            return {'CANCELLED'}
        self.report({'INFO'}, f"{job.total} predictions baked for {job.forecast.key.action}")
        return {'FINISHED'}


class DEFTNET_OT_render_grid(_ArmatureActionOperator, bpy.types.Operator):
    """Render a comparison grid of stick figures (rows: methods, columns: frames) to a PNG"""
    bl_idname = "deftnet.render_grid"
    bl_label = "Render Comparison Grid"

    filepath: bpy.props.StringProperty(name="Output", subtype='FILE_PATH',
                                       default="//deftnet_grid.png")
    rows: bpy.props.StringProperty(
        name="Rows", default="ground_truth,histrep,deftnet",
        description="Comma-separated rows: original, retimed, ground_truth, histrep, deftnet")
    frames: bpy.props.StringProperty(
        name="Frames", default="",
        description="Comma-separated frames for the columns; empty chooses them")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def run(self, context, obj, action):
        path = bpy.path.abspath(self.filepath)
        frames = render.parse_frames(self.frames)
        with progress(context, label=self.bl_label) as step:
            result = render.render_grid(obj, action, path, rows=self.rows, frames=frames,
                                        progress=step)
        self.report({'INFO'}, f"grid of {len(result.rows)} x {len(result.frames)} written to "
                              f"{result.path}")
        return {'FINISHED'}


classes = (DEFTNET_OT_auto_map, DEFTNET_OT_load_mapping, DEFTNET_OT_save_mapping,
           DEFTNET_OT_mark_contact, DEFTNET_OT_remove_contact, DEFTNET_OT_clear_contacts,
           DEFTNET_OT_detect_contacts, DEFTNET_OT_jump_to_contact, DEFTNET_OT_retime,
           DEFTNET_OT_show_ghosts, DEFTNET_OT_clear_ghosts, DEFTNET_OT_bake_predictions,
           DEFTNET_OT_render_grid)
register, unregister = bpy.utils.register_classes_factory(classes)
