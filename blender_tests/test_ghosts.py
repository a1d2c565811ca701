"""Prediction ghosts: geometry equals the predictor's output in world space, follows the
playhead, clears cleanly, caches, bakes as a cancellable job, keeps a readout per scene,
rejects bad input, and never leaks handlers. Driven by the committed metarig walk (the
shared mocap's BVH walk adds a second, real-mocap source where it is present)."""
import os
from types import SimpleNamespace

import addon_utils
import bpy
import numpy as np
import pytest

from ghost_fixtures import WALK, load_sample_walk, load_walk, predictor as make_predictor
from helpers import PKG, activate, draw_panel, installed

ghosts = installed("blender.ghosts")
operators = installed("blender.operators")
progress = installed("blender.progress")
pipeline = installed("blender.pipeline")
preview = installed("core.preview")
skeleton = installed("core.skeleton")

J = len(skeleton.CANONICAL_JOINTS)
BAKE_CHUNK = installed("core.forecast").BAKE_CHUNK


def _walker(load):
    pred = make_predictor()
    arm = load()
    ghosts.invalidate()
    yield arm, pred
    ghosts.clear(bpy.context.scene)
    ghosts.set_predictor(None)


@pytest.fixture
def walker():
    """The metarig walk (committed) and the predictor."""
    yield from _walker(load_sample_walk)


@pytest.fixture(params=["sample_rig", "mocap_bvh"])
def any_walker(request, empty_scene):
    """The metarig walk, and the shared mocap's BVH walk where it is present."""
    if request.param == "mocap_bvh" and not os.path.isfile(WALK):
        pytest.skip("shared mocap not found (the sample-rig case covers ghosts)")
    yield from _walker(load_sample_walk if request.param == "sample_rig" else load_walk)


def blender_joints(arm, frame, mapping):
    """World positions (J, 3) of the canonical joints ({joint: bone} ``mapping``), evaluated
    by Blender itself."""
    scene = bpy.context.scene
    scene.frame_set(frame)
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
def test_ghost_vertices_equal_predictor_output_in_world(any_walker, baked):
    arm, pred = any_walker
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
    mapping = pipeline.rig_mapping(arm)
    hist = np.array([blender_joints(arm, f, mapping) for f in range(first, frame + 1)])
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
        truth = (1 - w) * blender_joints(arm, lo, mapping) + \
            w * blender_joints(arm, lo + 1, mapping)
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


def _cached(arm):
    return ghosts.cached_forecast(arm, arm.animation_data.action)


def _show_unbaked(arm, frame):
    """Ghosts of ``arm`` shown at ``frame`` without the bake on show; the scene."""
    scene = bpy.context.scene
    scene.deftnet.ghosts.bake_on_show = False
    scene.frame_set(frame)
    show(arm)
    return scene


def test_bake_matches_on_the_fly_and_undo_invalidates(walker):
    arm, _ = walker
    scene = _show_unbaked(arm, 100)
    fly, _ = world_verts("histrep:12")
    ghosts.invalidate()
    activate(arm)
    assert bpy.ops.deftnet.bake_predictions() == {'FINISHED'}
    data = ghosts.readout()["data"]
    assert _cached(arm).baked_fraction("histrep") == 1.0
    scene.frame_set(101)
    scene.frame_set(100)
    baked, _ = world_verts("histrep:12")
    np.testing.assert_allclose(baked, fly, atol=1e-3 * data.height)
    ghosts._on_undo_redo(scene)                      # what undo_post/redo_post run
    assert _cached(arm).baked_fraction("histrep") < 0.05
    # and a real undo step
    ghosts.bake(scene)
    assert _cached(arm).baked_fraction("histrep") == 1.0
    name = arm.name
    bpy.ops.ed.undo_push(message="before")
    bpy.context.scene.frame_set(104)
    bpy.ops.ed.undo_push(message="after")
    bpy.ops.ed.undo()
    arm = bpy.data.objects[name]
    assert _cached(arm) is None or _cached(arm).baked_fraction("histrep") < 0.05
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
    data = _cached(arm)
    for f in range(100, 140, 3):
        scene.frame_set(f)
    assert _cached(arm) is data and data.baked_fraction("deftnet") == 1.0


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


# ---- Bake Predictions as a modal, cancellable job ---------------------------------------------
def _driven(op_class, log):
    """The operator's own modal code on a stand-in instance (background Blender has no
    window event loop to run a modal operator in)."""
    methods = {name: getattr(op_class, name) for name in
               ("modal", "cancel", "finish", "_begin", "_stop", "_end", "bl_label")}
    methods["report"] = lambda self, kind, text: log.append((set(kind), text))
    return type("Driven", (), methods)()


def _filled(data, model):
    return ~np.isnan(data.baked[model][:, 0, 0, 0])


def test_modal_bake_cancelled_after_chunks_keeps_the_cache_consistent(walker):
    arm, _ = walker
    scene = _show_unbaked(arm, 150)
    data = _cached(arm)
    data.baked["deftnet"][:] = np.nan                  # only what the job bakes
    data.baked["histrep"][:] = np.nan
    scene.frame_set(5)                                 # the refresh after the job predicts nothing
    log = []
    op = _driven(operators.DEFTNET_OT_bake_predictions, log)
    job = ghosts.bake_job(scene, arm)
    total = job.total
    assert total == sum(len(data.positions) - data.need[m] for m in ghosts.MODELS)
    op._begin(bpy.context, job)
    timer = SimpleNamespace(type='TIMER')
    for _ in range(3):
        assert op.modal(bpy.context, timer) == {'RUNNING_MODAL'}
    assert op.modal(bpy.context, SimpleNamespace(type='MOUSEMOVE')) == {'PASS_THROUGH'}
    assert op.modal(bpy.context, SimpleNamespace(type='ESC')) == {'CANCELLED'}
    done = 3 * BAKE_CHUNK
    assert log == [({'WARNING'}, f"Cancelled after {done} of {total} frames")]
    assert op._timer is None
    # whole chunks only: every stored prediction is complete, the rest untouched
    first = ghosts.MODELS[0]
    assert _filled(data, first).sum() == done and _filled(data, ghosts.MODELS[1]).sum() == 0
    assert np.isfinite(data.baked[first][_filled(data, first)]).all()
    # and valid: equal to predicting that frame on the fly
    i = int(np.flatnonzero(_filled(data, first))[-1])
    kept = data.baked[first][i].copy()
    data.baked[first][i] = np.nan
    np.testing.assert_allclose(data.prediction(first, i), kept, atol=1e-3 * data.height)
    # a later bake makes only the missing predictions, through the same steps
    assert ghosts.bake_job(scene, arm).total == total - done
    assert bpy.ops.deftnet.bake_predictions('INVOKE_DEFAULT') == {'FINISHED'}  # no window: at once
    assert all(data.baked_fraction(m) == 1.0 for m in ghosts.MODELS)


def test_modal_bake_runs_to_the_end_and_stops_when_the_action_changes(walker):
    arm, _ = walker
    scene = _show_unbaked(arm, 150)
    log = []
    op = _driven(operators.DEFTNET_OT_bake_predictions, log)
    data = _cached(arm)
    chunks = sum(-(-len(data.pending(m)) // BAKE_CHUNK) for m in ghosts.MODELS)
    op._begin(bpy.context, ghosts.bake_job(scene, arm))
    results = [op.modal(bpy.context, SimpleNamespace(type='TIMER'))]
    while results[-1] == {'RUNNING_MODAL'} and len(results) <= chunks:
        results.append(op.modal(bpy.context, SimpleNamespace(type='TIMER')))
    assert results[-1] == {'FINISHED'} and len(results) == chunks
    assert log[0][1].startswith(f"{op._job.total} predictions baked for ")
    assert _cached(arm).baked_fraction("deftnet") == 1.0
    # the action is edited mid-bake: the job stops with an error, the new forecast is clean
    ghosts.invalidate()
    log.clear()
    op._begin(bpy.context, ghosts.bake_job(scene, arm))
    assert op.modal(bpy.context, SimpleNamespace(type='TIMER')) == {'RUNNING_MODAL'}
    action = arm.animation_data.action
    fc = next(iter(installed("blender.anim_io").action_fcurves(action, arm)))
    fc.keyframe_points[0].co.y += 0.01                 # the user edits a key
    fc.update()
    action.update_tag()
    bpy.context.view_layer.update()                    # depsgraph_update_post drops the forecast
    assert op.modal(bpy.context, SimpleNamespace(type='TIMER')) == {'CANCELLED'}
    assert log and log[0][0] == {'ERROR'} and "changed during the bake" in log[0][1]
    assert _cached(arm) is None or _cached(arm).baked_fraction("histrep") == 0.0
    # Blender ends a running job itself (a file is loaded): its timer goes with it
    op._begin(bpy.context, ghosts.bake_job(scene, arm))
    assert op._timer is not None
    op.cancel(bpy.context)
    assert op._timer is None


def test_show_ghosts_bakes_through_the_job_and_reports_a_cancel(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(150)
    activate(arm)
    assert bpy.ops.deftnet.show_ghosts('INVOKE_DEFAULT') == {'FINISHED'}
    assert all(_cached(arm).baked_fraction(m) == 1.0 for m in ghosts.MODELS)
    ghosts.invalidate()
    log = []
    op = _driven(operators.DEFTNET_OT_show_ghosts, log)
    op._begin(bpy.context, ghosts.bake_job(scene, arm))
    op.modal(bpy.context, SimpleNamespace(type='TIMER'))
    assert op.modal(bpy.context, SimpleNamespace(type='RIGHTMOUSE')) == {'FINISHED'}
    assert log[0][0] == {'WARNING'}
    assert log[0][1].startswith(f"Bake cancelled after {BAKE_CHUNK} of ")
    assert not ghosts.ghost_objects(scene)["deftnet:4"].hide_viewport   # still shown


def test_progress_helper_ends_even_when_the_work_fails():
    seen = []
    with pytest.raises(ZeroDivisionError):
        with progress.progress(bpy.context, 10, "Work") as step:
            step(5)
            seen.append(5)
            1 / 0
    bar = progress.Progress(bpy.context, 4)
    bar.update(2)
    bar.end()
    bar.end()                                          # a second end is harmless
    assert seen == [5]


# ---- per-scene state and what invalidates a forecast --------------------------------------------
def test_each_scene_keeps_its_own_readout_until_a_file_loads(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(100)
    show(arm)
    other = bpy.data.scenes.new("Other")
    other.deftnet.ghosts.armature = arm
    other.deftnet.ghosts.show_histrep = False
    ghosts.future_poses(other, 130)
    assert ghosts.readout(scene)["frame"] == 100 and ghosts.readout()["frame"] == 100
    assert ghosts.readout(other)["frame"] == 130
    assert set(ghosts.readout(other)["errors"]) == {"deftnet"}
    assert set(ghosts.readout(scene)["errors"]) == set(ghosts.MODELS)
    ghosts._on_render_start(other)                     # what render_init runs for a render
    assert ghosts._view(other).rendering and not ghosts._view(scene).rendering
    ghosts._on_render_end(other)
    assert not ghosts._view(other).rendering
    bpy.ops.wm.read_homefile(use_empty=True)
    assert ghosts.readout()["frame"] is None and ghosts.readout()["data"] is None


def test_a_changed_rig_mapping_or_position_makes_a_new_forecast(walker):
    arm, _ = walker
    scene = bpy.context.scene
    scene.frame_set(120)
    show(arm)
    before = _cached(arm)
    a, _ = world_verts("ground_truth:8")
    mapping = pipeline.rig_mapping(arm)
    swapped = dict(mapping, wrist_l=mapping["wrist_r"], wrist_r=mapping["wrist_l"])
    pipeline.store_mapping(arm, swapped)
    scene.frame_set(120)
    now = _cached(arm)
    assert now is not None and now is not before
    b, _ = world_verts("ground_truth:8")
    wl, wr = (skeleton.CANONICAL_JOINTS.index(j) for j in ("wrist_l", "wrist_r"))
    np.testing.assert_allclose(b[wl], a[wr], atol=1e-6 * now.height)
    arm.location.x += 1.0
    bpy.context.view_layer.update()
    scene.frame_set(120)
    assert _cached(arm) is not now
    c, _ = world_verts("ground_truth:8")
    np.testing.assert_allclose(c[:J, 0] - b[:J, 0], 1.0, atol=1e-5)
