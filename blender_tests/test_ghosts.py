"""Prediction ghosts: geometry equals the predictor's output in world space, follows the
playhead, clears cleanly, caches, rejects bad input, and never leaks handlers."""
import os

import addon_utils
import bpy
import numpy as np
import pytest

from ghost_fixtures import WALK, load_walk, predictor as make_predictor
from helpers import PKG, activate, draw_panel, installed

ghosts = installed("blender.ghosts")
preview = installed("core.preview")
skeleton = installed("core.skeleton")

pytestmark = pytest.mark.skipif(not os.path.isfile(WALK), reason="shared mocap not found")
J = len(skeleton.CANONICAL_JOINTS)


@pytest.fixture
def walker(empty_scene):
    ghosts.invalidate()
    pred = make_predictor()
    arm = load_walk()
    yield arm, pred
    ghosts.clear(bpy.context.scene)
    ghosts.set_predictor(None)


def blender_joints(arm, frame):
    """World positions (J, 3) of the canonical joints, evaluated by Blender itself."""
    scene = bpy.context.scene
    scene.frame_set(frame)
    _, mapping = skeleton.map_bones([b.name for b in arm.data.bones])
    mw = arm.matrix_world
    return np.array([list(mw @ arm.pose.bones[mapping[j]].head)
                     for j in skeleton.CANONICAL_JOINTS])


def ghost_verts(tag):
    obj = ghosts.ghost_objects(bpy.context.scene)[tag]
    co = np.empty(3 * len(obj.data.vertices), np.float32)
    obj.data.vertices.foreach_get("co", co)
    return np.array(obj.matrix_world)[:3, :3] @ co.reshape(-1, 3).T + \
        np.array(obj.matrix_world)[:3, 3:4], obj


def world_verts(tag):
    v, obj = ghost_verts(tag)
    return v.T, obj


def show(arm):
    activate(arm)
    assert bpy.ops.deftnet.show_ghosts() == {'FINISHED'}


@pytest.mark.parametrize("baked", [False, True], ids=["on_the_fly", "baked"])
def test_ghost_vertices_equal_predictor_output_in_world(walker, baked):
    arm, pred = walker
    scene = bpy.context.scene
    scene.deftnet.ghosts.bake_on_show = baked
    arm.location = (0.5, -2.0, 0.0)                  # world != armature space
    arm.rotation_euler = (0.0, 0.0, 0.6)
    bpy.context.view_layer.update()
    frame = 110
    scene.frame_set(frame)
    show(arm)
    data = ghosts.readout()["data"]
    assert data.baked_fraction("deftnet") == (1.0 if baked else pytest.approx(0.0, abs=0.02))
    first = data.first
    hist = np.array([blender_joints(arm, f) for f in range(first, frame + 1)])
    scene.frame_set(frame)
    settings = scene.deftnet.ghosts
    offsets = preview.ghost_offsets(settings.horizon, settings.spacing)
    assert len(offsets) == 6
    for model in ghosts.MODELS:
        expect = pred.predict(hist, data.fps, model, period=data.period, frames=25,
                              up_axis=2, unit_to_mm=data.unit_to_mm).positions
        for k in offsets:
            v, obj = world_verts(f"{model}:{k}")
            assert not obj.hide_viewport and not obj.hide_render
            np.testing.assert_allclose(v[:J], expect[k - 1], atol=1e-3 * data.height)
            # the rendered geometry is the stick figure of those joints
            sticks = preview.stick_vertices(expect[k - 1], skeleton.CANONICAL_PARENTS,
                                            settings.thickness * data.height)
            np.testing.assert_allclose(v, sticks, atol=2e-3 * data.height)
    # the real future: Blender's own pose at frame + k * fps / 25
    for k in offsets:
        t = frame + k * data.fps / 25.0
        lo = int(np.floor(t))
        w = t - lo
        truth = (1 - w) * blender_joints(arm, lo) + w * blender_joints(arm, lo + 1)
        scene.frame_set(frame)
        v, _ = world_verts(f"ground_truth:{k}")
        np.testing.assert_allclose(v[:J], truth, atol=1e-3 * data.height)
    # readout: MPJPE per offset in mm, finite, for both models
    errs = ghosts.readout()["errors"]
    assert set(errs) == set(ghosts.MODELS)
    assert all(len(e) == len(offsets) and np.isfinite(e).all() for e in errs.values())


def test_ghosts_follow_the_playhead_and_clear(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(100)
    show(arm)
    coll = bpy.data.collections[ghosts.COLLECTION]
    assert coll.hide_select and all(o.hide_select for o in coll.objects)
    a, _ = world_verts("deftnet:8")
    t_a, _ = world_verts("ground_truth:8")
    scene.frame_set(120)
    b, _ = world_verts("deftnet:8")
    t_b, _ = world_verts("ground_truth:8")
    assert np.abs(a - b).max() > 0.01 * ghosts.readout()["data"].height
    assert np.abs(t_a - t_b).max() > 0.01 * ghosts.readout()["data"].height
    n_objects = len(bpy.data.objects)
    n_meshes = len(bpy.data.meshes)
    n_curves = len(bpy.data.curves)
    count = len(coll.objects)
    assert len(ghosts.ghost_objects(scene)) == 3 * 6
    labels = ghosts.label_objects(scene)
    assert {o.data.body for o in labels.values()} == {"DeFT-Net", "HistRep", "Truth"}
    assert count == 3 * 6 + 3
    assert bpy.ops.deftnet.clear_ghosts() == {'FINISHED'}
    assert ghosts.COLLECTION not in bpy.data.collections
    assert not [o for o in bpy.data.objects if ghosts.TAG in o or ghosts.LABEL_TAG in o]
    assert len(bpy.data.objects) == n_objects - count
    assert len(bpy.data.meshes) == n_meshes - 18
    assert len(bpy.data.curves) == n_curves - 3
    assert not [m for m in bpy.data.materials if m.name.startswith("Ghost ")]
    scene.frame_set(130)                               # no ghosts come back
    assert ghosts.COLLECTION not in bpy.data.collections


def test_settings_rebuild_objects_and_colours_fade(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(100)
    show(arm)
    settings = scene.deftnet.ghosts
    settings.show_histrep = False
    settings.spacing = 8
    tags = set(ghosts.ghost_objects(scene))
    assert tags == {f"{r}:{k}" for r in ("deftnet", "ground_truth") for k in (8, 16, 24)}
    objs = ghosts.ghost_objects(scene)
    alphas = [objs[f"deftnet:{k}"].color[3] for k in (8, 16, 24)]
    assert alphas[0] == pytest.approx(1.0) and alphas[0] > alphas[1] > alphas[2]
    assert set(ghosts.label_objects(scene)) == {"deftnet", "ground_truth"}
    # the label stands above the furthest ghost's head
    label = ghosts.label_objects(scene)["deftnet"]
    head, _ = world_verts("deftnet:24")
    head = head[skeleton.CANONICAL_JOINTS.index("head")]
    loc = np.array(label.matrix_world.translation)
    assert np.linalg.norm(loc[:2] - head[:2]) < 1e-3 * ghosts.readout()["data"].height
    assert loc[2] > head[2]


def test_history_too_short_hides_model_ghosts_only(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(5)
    show(arm)
    objs = ghosts.ghost_objects(scene)
    assert all(objs[f"{m}:4"].hide_viewport for m in ghosts.MODELS)
    assert not objs["ground_truth:4"].hide_viewport
    msgs = ghosts.readout()["messages"]
    assert "needs" in msgs["deftnet"] and "frames of history" in msgs["deftnet"]
    last = installed("blender.anim_io").action_frame_range(arm.animation_data.action)[1]
    scene.frame_set(last)                              # no real future at the end
    objs = ghosts.ghost_objects(scene)
    assert objs["ground_truth:24"].hide_viewport
    assert not objs["deftnet:24"].hide_viewport, ghosts.readout()["messages"]


def test_bake_matches_on_the_fly_and_undo_invalidates(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.deftnet.ghosts.bake_on_show = False
    scene.frame_set(100)
    show(arm)
    fly, _ = world_verts("histrep:12")
    ghosts.invalidate()
    activate(arm)
    assert bpy.ops.deftnet.bake_predictions() == {'FINISHED'}
    data = ghosts.readout()["data"]
    key = ghosts.data_key(arm, arm.animation_data.action)
    assert ghosts._cache[key].baked_fraction("histrep") == 1.0
    scene.frame_set(101)
    scene.frame_set(100)
    baked, _ = world_verts("histrep:12")
    np.testing.assert_allclose(baked, fly, atol=1e-3 * data.height)
    ghosts._on_undo_redo(scene)                      # what undo_post/redo_post run
    assert ghosts._cache[key].baked_fraction("histrep") < 0.05
    # and a real undo step
    ghosts.bake(scene)
    assert ghosts._cache[key].baked_fraction("histrep") == 1.0
    name = arm.name
    bpy.ops.ed.undo_push(message="before")
    bpy.context.scene.frame_set(104)
    bpy.ops.ed.undo_push(message="after")
    bpy.ops.ed.undo()
    arm = bpy.data.objects[name]
    key = ghosts.data_key(arm, arm.animation_data.action)
    assert key not in ghosts._cache or ghosts._cache[key].baked_fraction("histrep") < 0.05
    assert len(ghosts.ghost_objects(bpy.context.scene)) == 18


def test_bad_input_is_reported_and_scene_unchanged(walker):
    arm, _ = walker
    scene = bpy.context.scene
    n_objects = len(bpy.data.objects)
    bpy.ops.object.select_all(action='DESELECT')
    bpy.context.view_layer.objects.active = None
    with pytest.raises(RuntimeError, match="(?i)select an armature"):
        bpy.ops.deftnet.show_ghosts('EXEC_DEFAULT')
    # a rig whose bones cannot be mapped
    data = bpy.data.armatures.new("odd")
    odd = bpy.data.objects.new("odd", data)
    scene.collection.objects.link(odd)
    activate(odd)
    bpy.ops.object.mode_set(mode='EDIT')
    for name, head in (("a", (0, 0, 0)), ("b", (0, 0, 1))):
        bone = data.edit_bones.new(name)
        bone.head, bone.tail = head, (head[0], head[1], head[2] + 0.5)
    bpy.ops.object.mode_set(mode='OBJECT')
    odd.animation_data_create().action = arm.animation_data.action
    n_objects = len(bpy.data.objects)
    with pytest.raises(RuntimeError, match="not a biped: found 1 limb chain end.*missing"):
        bpy.ops.deftnet.show_ghosts('EXEC_DEFAULT')
    assert ghosts.COLLECTION not in bpy.data.collections
    assert len(bpy.data.objects) == n_objects
    assert scene.deftnet.ghosts.armature is None and not scene.deftnet.ghosts.enabled


def test_missing_models_are_a_clear_error(walker, tmp_path):
    arm, _ = walker
    ghosts.set_predictor(None)
    predict = installed("core.predict")
    (tmp_path / "models.json").write_text(open(os.path.join(
        installed("core.config").MODELS_DIR, "models.json")).read())
    with pytest.raises(predict.PredictError, match="model file missing"):
        predict.Predictor(model_dir=str(tmp_path))
    if not os.path.isfile(os.path.join(installed("core.config").MODELS_DIR, "deftnet.onnx")):
        activate(arm)
        with pytest.raises(RuntimeError, match="model file missing"):
            bpy.ops.deftnet.show_ghosts('EXEC_DEFAULT')
        assert ghosts.COLLECTION not in bpy.data.collections


def _our_handlers():
    out = {}
    for name, fn in ghosts.HANDLERS:
        out[name] = [h for h in getattr(bpy.app.handlers, name)
                     if getattr(h, "__name__", "") == fn.__name__
                     and getattr(h, "__module__", "").endswith("blender.ghosts")]
    return out


def test_handlers_survive_reload_and_are_removed_on_unregister(walker, tmp_path):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(100)
    show(arm)
    assert all(len(h) == 1 for h in _our_handlers().values())
    path = str(tmp_path / "ghosts.blend")
    bpy.ops.wm.save_as_mainfile(filepath=path)
    bpy.ops.wm.open_mainfile(filepath=path)
    assert all(len(h) == 1 for h in _our_handlers().values())
    scene = bpy.context.scene
    assert scene.deftnet.ghosts.enabled
    before, _ = world_verts("deftnet:4")
    scene.frame_set(115)
    after, _ = world_verts("deftnet:4")
    assert np.abs(before - after).max() > 0
    addon_utils.disable(PKG)
    try:
        assert all(len(h) == 0 for h in _our_handlers().values())
        assert not any(getattr(h, "__module__", "").endswith("blender.ghosts")
                       for name in dir(bpy.app.handlers) if not name.startswith("_")
                       for h in (getattr(bpy.app.handlers, name)
                                 if isinstance(getattr(bpy.app.handlers, name), list) else []))
    finally:
        addon_utils.enable(PKG, default_set=True)
    assert all(len(h) == 1 for h in _our_handlers().values())


def test_panel_draws_controls_and_error_readout(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(120)
    show(arm)
    log = [entry for part in ("DEFTNET_PT_ghosts", "DEFTNET_PT_ghosts_display",
                              "DEFTNET_PT_ghosts_accuracy") for entry in draw_panel(part)]
    ops = {x[1] for x in log if x[0] == "operator"}
    assert {"deftnet.show_ghosts", "deftnet.clear_ghosts", "deftnet.bake_predictions"} <= ops
    props = {x[1] for x in log if x[0] == "prop"}
    assert {"show_deftnet", "show_histrep", "show_ground_truth", "horizon", "spacing", "fade",
            "color_deftnet", "color_histrep", "color_ground_truth"} <= props
    labels = [x[1] for x in log if x[0] == "label"]
    assert any(t.startswith("DeFT-Net:") for t in labels) and any(t.startswith("HistRep:") for t in labels)
    assert any("MPJPE" in t for t in labels)


def test_cache_survives_scrubbing(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(100)
    show(arm)
    ghosts.bake(scene)
    key = ghosts.data_key(arm, arm.animation_data.action)
    for f in range(100, 140, 3):
        scene.frame_set(f)
    assert key in ghosts._cache and ghosts._cache[key].baked_fraction("deftnet") == 1.0


def test_spread_moves_models_sideways_and_keeps_truth(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(110)
    show(arm)
    d0, _ = world_verts("deftnet:8")
    h0, _ = world_verts("histrep:8")
    t0, _ = world_verts("ground_truth:8")
    scene.deftnet.ghosts.spread = 0.5
    d1, _ = world_verts("deftnet:8")
    h1, _ = world_verts("histrep:8")
    t1, _ = world_verts("ground_truth:8")
    data = ghosts.readout()["data"]
    left = preview.lateral_axis(data.positions[110 - data.first], skeleton.CANONICAL_JOINTS)
    np.testing.assert_allclose(d1 - d0, np.broadcast_to(0.5 * data.height * left, d0.shape),
                               atol=1e-3 * data.height)
    np.testing.assert_allclose(h1 - h0, np.broadcast_to(-0.5 * data.height * left, d0.shape),
                               atol=1e-3 * data.height)
    np.testing.assert_allclose(t1, t0, atol=1e-6 * data.height)
    assert abs(left[2]) < 1e-12 and np.linalg.norm(left) == pytest.approx(1.0)
