"""Contacts of both feet on the sample rigs with the installed extension: left-foot strikes,
confidence, contacts at the clip's edges, in-place and treadmill versions of a walk, the
L markers and their confidences, and the pure scoring of detections against labelled strikes."""
import os
import types

import bpy
import numpy as np
import pytest

from helpers import ROOT, RecordingLayout, installed
from helpers import SAMPLE_KNOWN as KNOWN, open_sample_rig as open_rig

anim_io = installed("blender.anim_io")
markers = installed("blender.markers")
pipeline = installed("blender.pipeline")
contacts = installed("core.contacts")
scoring = installed("core.contact_scoring")
motion_core = installed("core.motion")

WALKS = sorted(n for n, info in KNOWN.items() if info["kind"] == "walk")


def leg_points(obj, action, side):
    """(foot, toe, hips, leg length, fps, first frame) of one leg, armature space."""
    motion, _ = anim_io.read_motion(obj, action)
    foot, toe, hip = pipeline.foot_bones(obj, side=side.lower())
    heads = motion_core.joint_positions(motion)
    hips = heads[:, motion.bone_index(pipeline.rig_mapping(obj, joints=("hips",))["hips"])]
    return (heads[:, motion.bone_index(foot)], heads[:, motion.bone_index(toe)], hips,
            pipeline.leg_length(obj, foot, hip), motion.fps, int(motion.frame_start))


@pytest.mark.parametrize("name", WALKS)
def test_left_strikes_of_the_walks_lie_halfway_between_the_right_ones(name):
    obj, action, info = open_rig(name)
    found = pipeline.detect_feet(obj, action)
    right, left = found["R"].frames, found["L"].frames
    known = np.array(info["contacts"], dtype=float)
    assert np.abs(right - known).max() <= 1
    halfway = 0.5 * (known[:-1] + known[1:])       # the generator's left strikes
    inside = left[(left > known[0]) & (left < known[-1])]
    assert len(inside) == len(halfway), (list(left), list(halfway))
    assert np.abs(inside - halfway).max() <= 1, (list(left), list(halfway))
    events = sorted([(f, "R") for f in right] + [(f, "L") for f in left])
    sequence = "".join(s for _, s in events)
    assert "RR" not in sequence and "LL" not in sequence, sequence


def test_a_planted_left_foot_has_no_contacts():
    obj, action, info = open_rig("dance_step.blend")    # the left foot never leaves the floor
    found = pipeline.detect_feet(obj, action)
    assert len(found["L"].frames) == 0
    assert np.abs(found["R"].frames - np.array(info["contacts"])).max() <= 1


@pytest.mark.parametrize("name", sorted(KNOWN))
def test_confidence_is_one_per_contact_in_range(name):
    obj, action, _ = open_rig(name)
    for side, c in pipeline.detect_feet(obj, action).items():
        assert c.confidence.shape == c.frames.shape
        assert np.all((c.confidence >= 0.0) & (c.confidence <= 1.0)), (side, c.confidence)
    right = pipeline.detect_feet(obj, action)["R"].confidence
    assert np.median(right) >= 0.5, right          # clean procedural steps are not doubtful


@pytest.mark.parametrize("lead", [2, 3, 5])
def test_a_strike_near_the_clip_start_or_end_is_found(lead):
    obj, action, info = open_rig("unreal_walk.blend")
    foot, toe, _, leg, fps, first = leg_points(obj, action, "R")
    up = pipeline.armature_up(obj)
    known = np.array(info["contacts"]) - first
    start = known[1] - lead                         # the clip opens `lead` frames before it
    end = known[-2] + lead + 1                      # and closes `lead` frames after that one
    found = contacts.find_contacts(foot[start:end], toe[start:end], fps, up=up, leg_length=leg)
    expected = known[1:-1] - start
    assert len(found.frames) == len(expected), (list(found.frames), list(expected))
    assert np.abs(found.frames - expected).max() <= 1
    if lead == 2:           # barely seen coming down: the least sure contact of the clip
        assert found.confidence[0] < np.median(found.confidence[1:])


@pytest.mark.parametrize("name", WALKS)
def test_in_place_and_treadmill_walks_keep_their_strikes(name):
    obj, action, info = open_rig(name)
    up = pipeline.armature_up(obj)
    known = np.array(info["contacts"])
    for side in ("R", "L"):
        foot, toe, hips, leg, fps, first = leg_points(obj, action, side)
        flat = lambda x: x - np.outer(x @ up, up)
        reference = contacts.find_contacts(foot, toe, fps, up=up, leg_length=leg).frames
        if side == "R":
            assert np.abs(reference + first - known).max() <= 1
        root = flat(hips)                              # root motion removed frame by frame
        t = np.arange(len(foot))[:, None]
        belt = (root[-1] - root[0]) / (len(foot) - 1) * t   # a constant belt speed
        for moved in (root, belt):
            got = contacts.find_contacts(foot - moved, toe - moved, fps, up=up, leg_length=leg)
            assert len(got.frames) == len(reference), (side, list(got.frames), list(reference))
            assert np.abs(got.frames - reference).max() <= 1


def test_left_markers_are_written_with_confidence_and_cleared():
    obj, action, _ = open_rig("metarig_walk.blend")
    assert bpy.ops.deftnet.detect_contacts() == {'FINISHED'}
    found = pipeline.detect_feet(obj, action)
    left = markers.get_contacts(action, "L")
    assert list(left) == list(found["L"].frames) and len(left) >= 5
    names = sorted(m.name for m in action.pose_markers if markers.is_contact(m, "L"))
    assert names == [f"L_contact_{k:03d}" for k in range(1, len(left) + 1)]
    stored = markers.get_confidence(action, "L")
    assert sorted(stored) == list(left)
    assert np.allclose([stored[f] for f in left], found["L"].confidence)
    right = list(markers.get_contacts(action, "R"))
    assert bpy.ops.deftnet.remove_contact(frame=int(left[2]), side='L') == {'FINISHED'}
    assert int(left[2]) not in markers.get_confidence(action, "L")
    assert list(markers.get_contacts(action, "R")) == right          # right foot untouched
    markers.set_contacts(action, list(right) + [int(right[0]) + 3])  # marked by hand
    assert int(right[0]) + 3 not in markers.get_confidence(action, "R")
    assert int(right[0]) in markers.get_confidence(action, "R")
    assert bpy.ops.deftnet.clear_contacts() == {'FINISHED'}
    for side in ("R", "L"):
        assert len(markers.get_contacts(action, side)) == 0
        assert markers.get_confidence(action, side) == {}


def test_panel_lists_both_feet_with_confidence():
    obj, action, _ = open_rig("mixamo_walk.blend")
    assert bpy.ops.deftnet.detect_contacts() == {'FINISHED'}
    markers.set_contacts(action, list(markers.get_contacts(action, "R")) + [5])   # by hand
    action["deftnet_confidence_L"] = {str(f): 0.2 for f in markers.get_contacts(action, "L")}
    log = []
    panel = type("P", (), {"layout": RecordingLayout(log)})()
    bpy.types.DEFTNET_PT_contacts.draw(panel, bpy.context)
    assert [x[1] for x in log if x[0] == "list"] == ["DEFTNET_UL_contacts",
                                                      "DEFTNET_UL_left_contacts"]
    rows = {}
    for list_type in ("DEFTNET_UL_contacts", "DEFTNET_UL_left_contacts"):
        ui_list = getattr(bpy.types, list_type)
        this = types.SimpleNamespace(side=ui_list.side, bitflag_filter_item=1)   # as drawn
        flags, _ = ui_list.filter_items(this, bpy.context, action, "pose_markers")
        shown = [m for m, f in zip(action.pose_markers, flags) if f]
        assert len(shown) == len(markers.get_contacts(action, ui_list.side))
        rows[ui_list.side] = []
        for marker in shown:
            row_log = []
            ui_list.draw_item(this, bpy.context, RecordingLayout(row_log), action, marker,
                              0, None, "", 0)
            rows[ui_list.side].append(row_log)
    texts = {side: [x[1] for r in rs for x in r if x[0] == "label"] for side, rs in rows.items()}
    assert "hand" in texts["R"] and all(t == "0.20" for t in texts["L"])
    icons = [x[2] for r in rows["L"] for x in r
             if x[0] == "operator" and x[1] == "deftnet.jump_to_contact"]
    assert icons and set(icons) == {'ERROR'}                 # every left contact is doubtful


def test_matching_detections_to_labelled_strikes():
    truth = [1.0, 2.1, 3.2]
    detected = [0.98, 1.3, 2.16, 2.2, 5.0]          # 3.2 missed, 2.2 extra, 5.0 not scored
    m = scoring.match_strikes(detected, truth, 0.5)
    assert np.allclose(m.offsets[:2], [-0.02, 0.06]) and np.isnan(m.offsets[2])
    assert list(m.extras) == [1, 1, 0]              # 1.3 belongs to 1.0, 2.2 to 2.1
    s = scoring.summarize(m.offsets, m.extras, (0.02, 0.04, 0.06))
    assert s["n"] == 3 and s["misses"] == 1 and s["extras"] == 2
    assert s["hits"] == pytest.approx({0.02: 1 / 3, 0.04: 1 / 3, 0.06: 2 / 3})
    assert s["median"] == pytest.approx(0.02)
    narrow = scoring.match_strikes(detected, truth, [0.01, 0.5, 0.5])
    assert np.isnan(narrow.offsets[0]) and narrow.extras[0] == 0
    empty = scoring.match_strikes([], truth, 0.5)
    assert np.isnan(empty.offsets).all()


def test_evaluate_contacts_scores_the_force_plate_trials():
    pytest.importorskip("ezc3d", reason="the C3D reader ezc3d (scripts/evaluation-requirements"
                                        ".txt) is not installed in this Blender's Python")
    import sys
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    import evaluate_contacts
    truth = os.path.join(evaluate_contacts.GAIT, "heel_strikes.csv")
    if not os.path.isfile(truth):
        pytest.skip(f"shared gait data not found at {truth}")
    strikes, people = evaluate_contacts.read_truth(truth)
    args = evaluate_contacts.parse(["--group", "tuning"])
    results = evaluate_contacts.score_gait(args, strikes, people)
    row = results["tuning"]["overground"]["30 fps"]
    assert row["n"] == sum(len(t) for (f, _), t in strikes.items()
                           if people[f] not in evaluate_contacts.HOLDOUT)
    assert row["misses"] == 0 and row["hits"][0.06] > 0.9
