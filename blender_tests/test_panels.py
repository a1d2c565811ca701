"""The sidebar's panel tree and what each panel draws (recorded by helpers.RecordingLayout,
which also fails a property drawn split with its decorator left on), on the sample rigs."""
import bpy
import pytest

from ghost_fixtures import predictor as make_predictor
from helpers import activate, draw_panel, installed, open_sample_rig, panel_tree

ghosts = installed("blender.ghosts")
markers = installed("blender.markers")

WALK = "metarig_walk.blend"


@pytest.fixture
def walker():
    obj, action, _ = open_sample_rig(WALK)
    activate(obj)
    return obj, action


@pytest.fixture
def shown(walker):
    """The walker with ghosts following it at frame 120."""
    ghosts.invalidate()
    make_predictor()
    obj, action = walker
    markers.set_contacts(action, [9, 37, 68, 94, 124, 151, 183])
    bpy.context.scene.frame_set(120)
    assert bpy.ops.deftnet.show_ghosts() == {'FINISHED'}
    yield obj
    ghosts.clear(bpy.context.scene)
    ghosts.set_predictor(None)


def _kinds(log, kind):
    return [x[1] for x in log if x[0] == kind]


def test_panel_tree():
    tree = panel_tree("DeFT-Net")
    assert tree == {"DEFTNET_PT_contacts": ["DEFTNET_PT_mapping"], "DEFTNET_PT_mapping": [],
                    "DEFTNET_PT_retime": [],
                    "DEFTNET_PT_ghosts": ["DEFTNET_PT_ghosts_display",
                                          "DEFTNET_PT_ghosts_accuracy"],
                    "DEFTNET_PT_ghosts_display": [], "DEFTNET_PT_ghosts_accuracy": [],
                    "DEFTNET_PT_grid": []}
    for sub in ("DEFTNET_PT_ghosts_display", "DEFTNET_PT_ghosts_accuracy", "DEFTNET_PT_mapping"):
        assert 'DEFAULT_CLOSED' in getattr(bpy.types, sub).bl_options
    assert 'DEFAULT_CLOSED' not in getattr(bpy.types.DEFTNET_PT_ghosts, "bl_options", set())


def test_ghosts_header_is_the_on_off_toggle(empty_scene):
    assert draw_panel("DEFTNET_PT_ghosts", part="draw_header") == [("prop", "enabled")]
    assert draw_panel("DEFTNET_PT_ghosts_display", part="draw_header") == []


def test_ghost_panels_split_controls_display_and_accuracy(shown):
    main = draw_panel("DEFTNET_PT_ghosts")
    assert {"deftnet.show_ghosts", "deftnet.clear_ghosts", "deftnet.bake_predictions"} \
        <= set(_kinds(main, "operator"))
    assert {"show_deftnet", "show_histrep", "show_ground_truth", "color_deftnet",
            "bake_on_show"} <= set(_kinds(main, "prop"))
    assert f"Following {shown.name}" in _kinds(main, "label")
    display = _kinds(draw_panel("DEFTNET_PT_ghosts_display"), "prop")
    assert display == ["horizon", "spacing", "fade", "thickness", "spread"]
    accuracy = _kinds(draw_panel("DEFTNET_PT_ghosts_accuracy"), "label")
    assert accuracy[0] == "Frame 120: error vs real motion (MPJPE, mm)"
    assert any(t.startswith("DeFT-Net:") for t in accuracy)
    assert any(t.startswith("Gait period") for t in accuracy)


def test_accuracy_without_ghosts_says_how_to_get_them(walker):
    labels = _kinds(draw_panel("DEFTNET_PT_ghosts_accuracy"), "label")
    assert labels == ["Show ghosts to compare them with the real motion"]


def test_header_toggle_hides_and_brings_back_the_ghosts(shown):
    scene = bpy.context.scene
    settings = scene.deftnet.ghosts
    coll = ghosts.collection(scene, create=False)
    assert coll is not None and not coll.hide_viewport
    settings.enabled = False
    assert coll.hide_viewport and coll.hide_render
    scene.frame_set(130)                                   # not followed while off
    assert ghosts.readout()["frame"] == 120
    settings.enabled = True
    assert not coll.hide_viewport and not coll.hide_render
    assert ghosts.readout()["frame"] == 130                # back up to date at once


@pytest.mark.parametrize("mode", ['MEDIAN', 'FRAMES', 'BPM'])
def test_retime_panel_draws_each_period_mode(walker, mode):
    bpy.context.scene.deftnet.period_mode = mode
    log = draw_panel("DEFTNET_PT_retime")
    expected = {'MEDIAN': [], 'FRAMES': ["period"], 'BPM': ["bpm", "beats_per_cycle"]}[mode]
    assert _kinds(log, "prop") == ["period_mode", *expected, "in_place", "loop"]
    assert _kinds(log, "operator") == ["deftnet.retime"]


def test_panels_draw_without_an_armature_or_an_action(empty_scene):
    assert _kinds(draw_panel("DEFTNET_PT_contacts"), "label") == ["Select an armature"]
    data = bpy.data.armatures.new("Still")
    obj = bpy.data.objects.new("Still", data)
    bpy.context.scene.collection.objects.link(obj)
    activate(obj)
    log = draw_panel("DEFTNET_PT_contacts")
    assert "No active action" in _kinds(log, "label") and not _kinds(log, "list")
    for idname in ("DEFTNET_PT_mapping", "DEFTNET_PT_retime", "DEFTNET_PT_ghosts",
                   "DEFTNET_PT_ghosts_display", "DEFTNET_PT_grid"):
        assert draw_panel(idname)                          # draws, and draws something
