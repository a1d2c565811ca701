"""Operators for the rig mapping, foot contacts and periodic retiming (thin shells over
``pipeline``)."""
import os

import bpy
import numpy as np

from ..core import rig_presets
from ..core.contacts import DOUBTFUL_BELOW, ContactError
from ..core.errors import DeftNetError, sentence
from . import anim_io, ghosts, markers, nla_time, pipeline, render
from .progress import JobOperator, progress
from .properties import RetimeSettings

FOOT_ITEMS = (('R', "Right", "Right foot"), ('L', "Left", "Left foot"))


class _ArmatureOperator:
    """Shared poll and error reporting: subclasses implement ``run(context, *targets)``, the
    targets being the active armature (:meth:`targets`)."""

    @classmethod
    def poll(cls, context):
        problem = cls.problem(context.active_object)
        if problem is not None:
            cls.poll_message_set(problem)
        return problem is None

    @staticmethod
    def problem(obj):
        """Why the operator cannot run on ``obj`` (None when it can)."""
        if obj is None or obj.type != 'ARMATURE':
            return "Select an armature first"
        if obj.mode == 'EDIT':
            return "Leave Edit Mode first (the bones are being edited)"
        return None

    def targets(self, context):
        """The arguments of ``run`` after the context."""
        return (context.active_object,)

    def execute(self, context):
        try:
            return self.run(context, *self.targets(context))
        except DeftNetError as err:
            self.report({'ERROR'}, sentence(str(err)))
            return {'CANCELLED'}


class _ArmatureActionOperator(_ArmatureOperator):
    """Like :class:`_ArmatureOperator` for an armature with an active action (the tweaked
    strip's action in NLA tweak mode): ``run(context, obj, action)``."""

    @staticmethod
    def problem(obj):
        problem = _ArmatureOperator.problem(obj)
        if problem is None:
            try:
                anim_io.armature_action(obj)
            except anim_io.AnimIOError as err:
                return sentence(str(err))
        return problem

    def targets(self, context):
        return anim_io.armature_action(context.active_object)


def _at_frame(obj, frame: int) -> str:
    """"frame F" of the action, with the scene frame beside it when the NLA maps them."""
    if not nla_time.is_tweaking(obj):
        return f"frame {frame}"
    return f"action frame {frame} (scene frame {nla_time.action_to_scene_frame(obj, frame):g})"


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


class _ContactsOperator(_ArmatureActionOperator):
    """Edits the contact markers of the active action (in its frames): undoable."""
    bl_options = {'REGISTER', 'UNDO'}


class DEFTNET_OT_mark_contact(_ContactsOperator, bpy.types.Operator):
    """Mark the current frame as a right-foot contact (heel strike)"""
    bl_idname = "deftnet.mark_contact"
    bl_label = "Mark Contact"

    def run(self, context, obj, action):
        frame = nla_time.nearest_action_frame(obj, context.scene.frame_current)
        first, last = anim_io.action_frame_range(action)
        if not first <= frame <= last:
            raise ContactError(f"{_at_frame(obj, frame)} is outside the action's frames "
                               f"{first}-{last}")
        existing = markers.get_contacts(action)
        if frame in existing:
            self.report({'WARNING'}, sentence(f"{_at_frame(obj, frame)} is already a contact"))
            return {'CANCELLED'}
        markers.set_contacts(action, list(existing) + [frame])
        self.report({'INFO'}, f"Contact marked at {_at_frame(obj, frame)}")
        return {'FINISHED'}


class DEFTNET_OT_remove_contact(_ContactsOperator, bpy.types.Operator):
    """Remove the contact of one foot at a frame of the action (default: the current frame)"""
    bl_idname = "deftnet.remove_contact"
    bl_label = "Remove Contact"
    bl_options = {'REGISTER', 'UNDO', 'INTERNAL'}      # the contact lists' row button

    frame: bpy.props.IntProperty(name="Frame", options={'SKIP_SAVE'},
                                 description="Contact frame of the action to remove "
                                             "(not set: the current frame)")
    side: bpy.props.EnumProperty(name="Foot", items=FOOT_ITEMS, default='R')

    def run(self, context, obj, action):
        frame = self.frame if self.properties.is_property_set("frame") else \
            nla_time.nearest_action_frame(obj, context.scene.frame_current)
        existing = list(markers.get_contacts(action, self.side))
        if frame not in existing:
            raise ContactError(f"no contact at {_at_frame(obj, frame)}")
        existing.remove(frame)
        markers.set_contacts(action, existing, self.side)
        return {'FINISHED'}


class DEFTNET_OT_clear_contacts(_ContactsOperator, bpy.types.Operator):
    """Remove every foot contact (right and left) of the active action"""
    bl_idname = "deftnet.clear_contacts"
    bl_label = "Clear Contacts"

    def run(self, context, obj, action):
        for side in markers.PREFIXES:
            markers.set_contacts(action, [], side)
        return {'FINISHED'}


class DEFTNET_OT_detect_contacts(_ContactsOperator, bpy.types.Operator):
    """Detect the heel strikes of both feet from their trajectories and mark them"""
    bl_idname = "deftnet.detect_contacts"
    bl_label = "Detect Contacts"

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
    """Move the playhead to a contact (to where the NLA plays that frame of the action)"""
    bl_idname = "deftnet.jump_to_contact"
    bl_label = "Jump to Contact"
    bl_options = {'INTERNAL'}                         # the contact lists' row button

    frame: bpy.props.IntProperty(name="Frame", description="Contact frame of the action")

    def run(self, context, obj, action):
        nla_time.set_scene_to_action_frame(context.scene, obj, self.frame)
        return {'FINISHED'}


class DEFTNET_OT_retime(RetimeSettings, _ArmatureActionOperator, bpy.types.Operator):
    """Resample every contact-to-contact cycle to one period into a new action"""
    bl_idname = "deftnet.retime"
    bl_label = "Make Periodic"
    bl_options = {'REGISTER', 'UNDO'}

    def invoke(self, context, event):
        for name, value in context.scene.deftnet.retime_settings().items():
            if not self.properties.is_property_set(name):
                setattr(self, name, value)
        return self.execute(context)

    def run(self, context, obj, action):
        with progress(context, label=self.bl_label) as step:
            new_action, slot, result = pipeline.retime(
                obj, action, self.period_mode, period=self.period, bpm=self.bpm,
                beats_per_cycle=self.beats_per_cycle, in_place=self.in_place, loop=self.loop,
                progress=step)
        left_tweak = pipeline.show_result(obj, context.scene, new_action, slot, result, self.loop)
        self.report({'INFO'}, f"{new_action.name}: {len(result.contacts) - 1} cycles of "
                              f"{result.period:.3g} frames"
                              + (" (NLA tweak mode ended to show it)" if left_tweak else ""))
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
        description="Comma-separated scene frames for the columns (in NLA tweak mode, the "
                    "action frames the tweaked strip plays there); empty chooses them")

    def invoke(self, context, event):
        context.window_manager.fileselect_add(self)
        return {'RUNNING_MODAL'}

    def run(self, context, obj, action):
        path = bpy.path.abspath(self.filepath)
        frames = render.parse_frames(self.frames)
        if frames is not None:
            frames = [nla_time.nearest_action_frame(obj, f) for f in frames]
        with progress(context, label=self.bl_label) as step:
            result = render.render_grid(obj, action, path, rows=self.rows, frames=frames,
                                        progress=step)
        self.report({'INFO'}, f"Grid of {len(result.rows)} x {len(result.frames)} written to "
                              f"{result.path}")
        return {'FINISHED'}


classes = (DEFTNET_OT_auto_map, DEFTNET_OT_load_mapping, DEFTNET_OT_save_mapping,
           DEFTNET_OT_mark_contact, DEFTNET_OT_remove_contact, DEFTNET_OT_clear_contacts,
           DEFTNET_OT_detect_contacts, DEFTNET_OT_jump_to_contact, DEFTNET_OT_retime,
           DEFTNET_OT_show_ghosts, DEFTNET_OT_clear_ghosts, DEFTNET_OT_bake_predictions,
           DEFTNET_OT_render_grid)
register, unregister = bpy.utils.register_classes_factory(classes)
