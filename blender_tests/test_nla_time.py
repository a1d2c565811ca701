"""NLA-aware time: an action tweaked in an offset, scaled NLA strip. Contacts live in the
action's frames, the playhead in the scene's; marking, jumping, the contact list, detection and
retiming must agree with the same action played plainly."""
import types

import bpy
import numpy as np
import pytest

from helpers import RecordingLayout, action_keys, activate, draw_panel, installed, open_sample_rig

markers = installed("blender.markers")
nla_time = installed("blender.nla_time")

WALK = "metarig_walk.blend"                 # action frames 1-194
START, SCALE = 20, 2.0                      # action frame a plays at scene 20 + 2 (a - 1)


def scene_frame(a):
    return START + SCALE * (a - 1)


def tweak_in_strip(obj, start=START, scale=SCALE, repeat=1.0):
    """Move ``obj``'s action into an NLA strip at ``start``, scaled, and tweak it."""
    adt = obj.animation_data
    action = adt.action
    track = adt.nla_tracks.new()
    strip = track.strips.new(action.name, start, action)
    strip.scale, strip.repeat = scale, repeat
    adt.action = None
    adt.nla_tracks.active = track
    strip.select = True
    adt.use_tweak_mode = True
    assert adt.use_tweak_mode and adt.action == action
    return action


@pytest.fixture
def walker():
    obj, _, _ = open_sample_rig(WALK)
    activate(obj)
    return obj


def test_frames_map_through_the_tweaked_strip(walker):
    assert nla_time.scene_to_action_frame(walker, 50) == 50        # a plain action: scene time
    tweak_in_strip(walker, repeat=2.0)
    assert nla_time.is_tweaking(walker)
    assert nla_time.scene_to_action_frame(walker, 50) == pytest.approx(16.0)
    assert nla_time.action_to_scene_frame(walker, 16) == pytest.approx(50.0)
    np.testing.assert_allclose(nla_time.action_to_scene_frames(walker, [1, 16, 40.5]),
                               [scene_frame(1), 50, scene_frame(40.5)])
    # like Blender's key tools in tweak mode, time runs on past the first repeat
    second = scene_frame(194) + SCALE * 15                  # 15 action frames into repeat 2
    assert nla_time.scene_to_action_frame(walker, second) == pytest.approx(194 + 15)
    assert nla_time.nearest_action_frame(walker, 51) == 17    # 16.5 rounds up


def test_mark_at_a_scene_frame_lands_on_the_action_frame_and_jumps_back(walker):
    action = tweak_in_strip(walker)
    scene = bpy.context.scene
    scene.frame_set(50)
    assert bpy.ops.deftnet.mark_contact() == {'FINISHED'}
    assert list(markers.get_contacts(action)) == [16]
    scene.frame_set(1)
    assert bpy.ops.deftnet.jump_to_contact(frame=16) == {'FINISHED'}
    assert scene.frame_current == 50 and scene.frame_subframe == pytest.approx(0.0)
    scene.frame_set(int(scene_frame(193)))                      # 404: inside the strip, not 1-194
    assert bpy.ops.deftnet.mark_contact() == {'FINISHED'}
    assert list(markers.get_contacts(action)) == [16, 193]
    assert bpy.ops.deftnet.remove_contact() == {'FINISHED'}         # at the playhead: 193
    assert list(markers.get_contacts(action)) == [16]


def test_contact_list_shows_scene_frames(walker):
    action = tweak_in_strip(walker)
    markers.set_contacts(action, [16])
    labels = [x[1] for x in draw_panel("DEFTNET_PT_contacts") if x[0] == "label"]
    assert any("NLA strip" in t for t in labels)
    ui_list = bpy.types.DEFTNET_UL_contacts
    row = []
    this = types.SimpleNamespace(side="R")
    ui_list.draw_item(this, bpy.context, RecordingLayout(row), action, action.pose_markers[0],
                      0, None, "", 0)
    assert ("operator", "deftnet.jump_to_contact", 'MARKER_HLT', "Frame 50") in row


def _detect_and_retime(obj):
    assert bpy.ops.deftnet.detect_contacts() == {'FINISHED'}
    action = obj.animation_data.action
    found = {side: list(markers.get_contacts(action, side)) for side in ("R", "L")}
    conf = {side: markers.get_confidence(action, side) for side in ("R", "L")}
    assert bpy.ops.deftnet.retime(period_mode='FRAMES', period=30) == {'FINISHED'}
    new = obj.animation_data.action
    return found, conf, new


def test_detection_and_retime_agree_with_the_plain_action(walker):
    plain_found, plain_conf, plain_new = _detect_and_retime(walker)
    plain_keys, plain_name = action_keys(plain_new, walker), plain_new.name
    plain_range = (bpy.context.scene.frame_start, bpy.context.scene.frame_end)
    obj, _, _ = open_sample_rig(WALK)
    activate(obj)
    tweak_in_strip(obj)
    found, conf, new = _detect_and_retime(obj)
    assert found == plain_found and conf == plain_conf
    assert not nla_time.is_tweaking(obj)           # tweak mode ended to show the new action
    assert new.name == plain_name and action_keys(new, obj) == plain_keys
    assert (bpy.context.scene.frame_start, bpy.context.scene.frame_end) == plain_range
    assert len(obj.animation_data.nla_tracks[0].strips) == 1     # the strip is left as it was


def test_grid_columns_are_typed_in_scene_frames(walker, monkeypatch, tmp_path):
    render = installed("blender.render")
    tweak_in_strip(walker)
    seen = {}

    def grid(obj, action, path, frames=None, **kwargs):       # what the renderer is given
        seen.update(action=action, frames=frames)
        return types.SimpleNamespace(rows=["original"], frames=frames, path=path)

    monkeypatch.setattr(render, "render_grid", grid)
    assert bpy.ops.deftnet.render_grid('EXEC_DEFAULT', filepath=str(tmp_path / "grid.png"),
                                       rows="original", frames="50,60,71") == {'FINISHED'}
    assert seen == {"action": walker.animation_data.action, "frames": [16, 21, 27]}


def test_ghosts_show_the_action_frame_the_tweaked_strip_plays(walker):
    from ghost_fixtures import predictor
    ghosts = installed("blender.ghosts")
    scene = bpy.context.scene
    predictor()
    ghosts.invalidate()
    scene.deftnet.ghosts.bake_on_show = False
    try:
        scene.frame_set(60)
        assert bpy.ops.deftnet.show_ghosts() == {'FINISHED'}
        plain = ghosts.future_poses(scene)
        assert plain.frame == 60
        tweak_in_strip(walker)
        scene.frame_set(int(scene_frame(60)))                     # scene 138 plays action 60
        assert ghosts.update(scene)
        shown = ghosts.future_poses(scene)
        assert shown.frame == 60 and ghosts.readout(scene)["frame"] == 60
        assert plain.poses["ground_truth"] is not None
        for row, poses in plain.poses.items():
            if poses is None:                    # a model whose history is too short here
                assert shown.poses[row] is None
            else:
                np.testing.assert_allclose(shown.poses[row], poses)
        scene.frame_set(int(scene_frame(60)) + 1)                 # half-way to action 61
        assert ghosts.future_poses(scene).frame == 61
    finally:
        ghosts.clear(scene)
        ghosts.set_predictor(None)
