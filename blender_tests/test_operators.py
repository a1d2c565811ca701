"""The panel's operators on the committed sample rigs: contacts, detection, retiming, poll
messages, the retime settings declared once, list-row helpers, bad input."""
import types

import bpy
import numpy as np
import pytest

from helpers import SAMPLE_RIG_INFO, action_keys, activate, installed, open_sample_rig

markers = installed("blender.markers")
anim_io = installed("blender.anim_io")
pipeline = installed("blender.pipeline")
properties = installed("blender.properties")

WALK = "metarig_walk.blend"                 # 194 frames at 24 fps, seven right heel strikes
DATA_CHANGING = ["mark_contact", "remove_contact", "clear_contacts", "detect_contacts", "retime",
                 "show_ghosts", "clear_ghosts", "auto_map", "load_mapping"]
NEED_ARMATURE = [name for name in DATA_CHANGING if name != "clear_ghosts"]


def _fails(operator, match, **kwargs):
    """Run ``operator``; it must report an error matching ``match`` (bpy.ops raises it)."""
    with pytest.raises(RuntimeError, match=match):
        operator(**kwargs)


@pytest.fixture
def walker():
    obj, _, _ = open_sample_rig(WALK)
    activate(obj)
    return obj


@pytest.mark.parametrize("name", DATA_CHANGING)
def test_data_changing_operators_are_undoable(name):
    cls = getattr(bpy.types, f"DEFTNET_OT_{name}")
    assert {'REGISTER', 'UNDO'} <= set(cls.bl_options)


@pytest.mark.parametrize("name", NEED_ARMATURE)
def test_no_armature_gives_a_clear_message(empty_scene, name):
    with pytest.raises(RuntimeError, match="Select an armature"):
        getattr(bpy.ops.deftnet, name)()


def test_mark_remove_clear_contacts(walker):
    action = walker.animation_data.action
    scene = bpy.context.scene
    for frame in (40, 12, 70):
        scene.frame_set(frame)
        assert bpy.ops.deftnet.mark_contact() == {'FINISHED'}
    assert list(markers.get_contacts(action)) == [12, 40, 70]
    assert [m.name for m in sorted(action.pose_markers, key=lambda m: m.frame)] == \
        ["R_contact_001", "R_contact_002", "R_contact_003"]
    scene.frame_set(40)
    assert bpy.ops.deftnet.mark_contact() == {'CANCELLED'}          # already a contact
    assert bpy.ops.deftnet.remove_contact() == {'FINISHED'}
    assert list(markers.get_contacts(action)) == [12, 70]
    _fails(bpy.ops.deftnet.remove_contact, "Error: No contact at frame 13", frame=13)
    scene.frame_set(5000)
    _fails(bpy.ops.deftnet.mark_contact, "outside the action")
    other = action.pose_markers.new("pose_library_pose")
    other.frame = 3
    assert bpy.ops.deftnet.clear_contacts() == {'FINISHED'}
    assert len(markers.get_contacts(action)) == 0
    assert [m.name for m in action.pose_markers] == ["pose_library_pose"]


def test_detect_then_retime_leaves_the_source_untouched(walker):
    source = walker.animation_data.action
    before = action_keys(source, walker)
    assert bpy.ops.deftnet.detect_contacts() == {'FINISHED'}
    detected = markers.get_contacts(source)
    assert len(detected) == len(SAMPLE_RIG_INFO[WALK]["contacts"])
    after_detect = action_keys(source, walker)
    assert after_detect == before                                   # markers only
    assert bpy.ops.deftnet.retime(period_mode='FRAMES', period=32) == {'FINISHED'}
    new = walker.animation_data.action
    assert new != source and new.name == source.name + ".periodic"
    assert action_keys(source, walker) == before
    out = markers.get_contacts(new)
    assert list(np.diff(out)) == [32] * (len(detected) - 1)
    assert new.frame_range[:] == pytest.approx((out[0], out[-1]))


def test_retime_bad_input_changes_nothing(walker):
    source = walker.animation_data.action
    actions_before = set(bpy.data.actions)
    _fails(bpy.ops.deftnet.retime, "at least two contacts.*found 0")
    markers.set_contacts(source, [40])
    _fails(bpy.ops.deftnet.retime, "at least two contacts.*found 1")
    markers.set_contacts(source, [40, 70, 100])
    _fails(bpy.ops.deftnet.retime, "at least 2 frames", period_mode='FRAMES', period=1.5)
    _fails(bpy.ops.deftnet.retime, "above 0 BPM", period_mode='BPM', bpm=0)
    _fails(bpy.ops.deftnet.retime, "above 0 BPM", period_mode='BPM', bpm=-90)
    marker = source.pose_markers.new("R_contact_999")
    marker.frame = 9000                                            # outside the action
    _fails(bpy.ops.deftnet.retime, "inside the action")
    assert set(bpy.data.actions) == actions_before
    assert walker.animation_data.action == source


def test_unknown_mapped_bone_is_reported(walker):
    pipeline.store_mapping(walker, {"ankle_r": "no_such_bone"})   # the other rows left empty
    _fails(bpy.ops.deftnet.detect_contacts, "'no_such_bone' not found")
    assert len(markers.get_contacts(walker.animation_data.action)) == 0


def test_single_bone_rig_is_refused_as_no_biped(empty_scene):
    data = bpy.data.armatures.new("Blob")
    obj = bpy.data.objects.new("Blob", data)
    bpy.context.scene.collection.objects.link(obj)
    activate(obj)
    bpy.ops.object.mode_set(mode='EDIT')
    eb = data.edit_bones.new("thing")
    eb.tail = (0, 0, 1)
    bpy.ops.object.mode_set(mode='OBJECT')
    obj.pose.bones["thing"].keyframe_insert("location", frame=1)
    obj.pose.bones["thing"].keyframe_insert("location", frame=10)
    _fails(bpy.ops.deftnet.detect_contacts, r"not a biped: found 1 limb chain end.*'thing'.*"
                                            "missing branches")


def test_no_action_is_reported(empty_scene):
    data = bpy.data.armatures.new("Still")
    obj = bpy.data.objects.new("Still", data)
    bpy.context.scene.collection.objects.link(obj)
    activate(obj)
    for name in ("mark_contact", "detect_contacts", "retime", "clear_contacts"):
        _fails(getattr(bpy.ops.deftnet, name), "Armature 'Still' has no active action")


def test_contacts_survive_save_and_reload(walker, tmp_path):
    assert bpy.ops.deftnet.detect_contacts() == {'FINISHED'}
    name = walker.animation_data.action.name
    expected = list(markers.get_contacts(walker.animation_data.action))
    path = str(tmp_path / "walk.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    assert list(markers.get_contacts(bpy.data.actions[name])) == expected


def test_retime_settings_are_declared_once(empty_scene):
    scene_props = empty_scene.deftnet.bl_rna.properties
    op_props = bpy.ops.deftnet.retime.get_rna_type().properties
    names = list(properties.RetimeSettings.__annotations__)
    assert names == ["period_mode", "period", "bpm", "beats_per_cycle", "in_place", "loop"]
    for name in names:
        a, b = scene_props[name], op_props[name]
        assert (a.name, a.description, a.default) == (b.name, b.description, b.default), name
    assert {p.identifier for p in op_props} - {"rna_type"} == set(names)


def test_retime_invoke_takes_the_scene_settings_unless_given(walker):
    settings = bpy.context.scene.deftnet
    settings.period_mode, settings.period, settings.loop = 'FRAMES', 28.0, True
    given = {"period": 26.0}
    # background Blender runs no invoke without a window: call it as the panel's button does
    op = types.SimpleNamespace(
        properties=types.SimpleNamespace(is_property_set=lambda name: name in given),
        execute=lambda context: {'FINISHED'}, **given)
    assert bpy.types.DEFTNET_OT_retime.invoke(op, bpy.context, None) == {'FINISHED'}
    assert (op.period_mode, op.period, op.loop, op.bpm) == ('FRAMES', 26.0, True, settings.bpm)
    source = walker.animation_data.action
    markers.set_contacts(source, [20, 50, 80, 110])
    assert bpy.ops.deftnet.retime(**settings.retime_settings()) == {'FINISHED'}
    assert list(np.diff(markers.get_contacts(walker.animation_data.action))) == [28] * 3
    assert settings.period == 28.0                      # the scene's settings stay as they were


def test_row_helpers_are_internal():
    for name in ("jump_to_contact", "remove_contact"):
        assert 'INTERNAL' in getattr(bpy.types, f"DEFTNET_OT_{name}").bl_options
    for name in ("mark_contact", "detect_contacts", "retime", "clear_contacts"):
        assert 'INTERNAL' not in getattr(bpy.types, f"DEFTNET_OT_{name}").bl_options


def test_remove_contact_takes_any_frame_and_defaults_to_the_playhead(walker):
    action = walker.animation_data.action
    markers.set_contacts(action, [-5, 0, 40])              # negative frames are frames
    bpy.context.scene.frame_set(40)
    assert bpy.ops.deftnet.remove_contact(frame=-5) == {'FINISHED'}
    assert list(markers.get_contacts(action)) == [0, 40]
    assert bpy.ops.deftnet.remove_contact() == {'FINISHED'}       # not remembered: frame 40
    assert list(markers.get_contacts(action)) == [0]


def test_jump_to_contact_moves_the_playhead(walker):
    assert bpy.ops.deftnet.jump_to_contact(frame=37) == {'FINISHED'}
    assert bpy.context.scene.frame_current == 37


def test_edit_mode_is_refused_in_poll(walker):
    bpy.ops.object.mode_set(mode='EDIT')
    try:
        for name in ("detect_contacts", "mark_contact", "auto_map", "retime"):
            _fails(getattr(bpy.ops.deftnet, name), "Leave Edit Mode first")
    finally:
        bpy.ops.object.mode_set(mode='OBJECT')
    assert bpy.ops.deftnet.detect_contacts() == {'FINISHED'}
