"""Rig mapping from structure: a zoo of generated rig conventions (named and anonymised),
every shared BVH, the sample rigs, refusals of non-bipeds, presets, and the mapping table
on real armatures (auto map, load/save operators, edited rows used by detection)."""
import json
import os
import sys

import bpy
import numpy as np
import pytest

from helpers import MOCAP, ROOT, SAMPLE_RIGS, activate, installed, open_sample_rig

sys.path.insert(0, os.path.join(ROOT, "scripts", "dev"))
import rig_zoo  # noqa: E402

rig_mapping = installed("core.rig_mapping")
rig_presets = installed("core.rig_presets")
skeleton = installed("core.skeleton")
bvh = installed("core.bvh")
pipeline = installed("blender.pipeline")

JOINTS = skeleton.CANONICAL_JOINTS
BVH_FILES = sorted(
    os.path.join(folder, f)
    for base in (MOCAP, os.path.join(os.path.dirname(MOCAP), "mocap_more"))
    for folder, _, files in os.walk(base) for f in files if f.endswith(".bvh"))
needs_mocap = pytest.mark.skipif(not BVH_FILES, reason=f"shared mocap not found at {MOCAP}")
PRESET_OF = {"mixamo1_apose_yup": "mixamo", "reallusion_cc3": "reallusion_cc",
             "reallusion_cc4_namespaced": "reallusion_cc"}


def map_zoo_rig(rig):
    return rig_mapping.map_rig(rig.names, rig.parents, rig.heads, rig.tails, rig.deform)


@pytest.mark.parametrize("spec", rig_zoo.CONVENTIONS, ids=lambda s: s["id"])
def test_every_zoo_convention_maps_all_19_joints(spec):
    rig = rig_zoo.zoo_rig(spec)
    found = map_zoo_rig(rig)
    assert found.bones == rig.truth
    assert found.overall == "high" and not any(found.guessed.values())


def test_zoo_has_15_conventions_with_varied_axes_poses_and_extras():
    specs = rig_zoo.CONVENTIONS
    assert len(specs) >= 15
    assert len({s.get("axes") for s in specs}) >= 4 and any(s.get("a_pose") for s in specs)
    for extra in ("fingers", "ik", "twist", "face", "org", "root", "hip_offset", "split_pelvis"):
        assert any(s.get(extra) for s in specs), extra


def test_anonymised_zoo_maps_by_structure_without_swapping_sides():
    right = total = 0
    for spec in rig_zoo.CONVENTIONS:
        rig = rig_zoo.anonymised(rig_zoo.zoo_rig(spec), seed=len(spec["id"]))
        assert not any(n in rig.names for n in rig_zoo.zoo_rig(spec).names)
        found = map_zoo_rig(rig)
        right += sum(found.bones[j] == rig.truth[j] for j in JOINTS)
        total += len(JOINTS)
        for j in JOINTS:
            if j[-2:] in ("_l", "_r"):
                other = j[:-1] + ("r" if j[-1] == "l" else "l")
                assert found.bones[j] != rig.truth[other], (spec["id"], j)
        assert found.overall != "high"          # no name confirms anything
    assert right / total >= 0.95, (right, total)


def test_axes_are_found_not_assumed():
    spec = next(s for s in rig_zoo.CONVENTIONS if s.get("axes") == "z_up_x_forward")
    found = map_zoo_rig(rig_zoo.zoo_rig(spec))
    np.testing.assert_allclose(found.up, [0, 0, 1], atol=0.05)
    np.testing.assert_allclose(found.forward, [1, 0, 0], atol=0.05)
    np.testing.assert_allclose(found.left, [0, 1, 0], atol=0.05)


@needs_mocap
def test_every_shared_bvh_maps_high_and_as_the_models_were_trained():
    """Every shared clip (skeleton and first frame): high confidence, and the same joints the
    shipped models saw (the exact-name profiles of the training data)."""
    for path in BVH_FILES:
        motion = bvh.read_bvh(path, max_frames=1)
        found = rig_mapping.map_motion(motion)
        assert found.overall == "high", (path, found.notes)
        assert found.bones == skeleton.map_bones(motion.bone_names)[1], path


@pytest.mark.parametrize("rig", [rig_zoo.quadruped(tail=True), rig_zoo.quadruped(tail=False)],
                         ids=["with_tail", "no_tail"])
def test_quadruped_is_refused_saying_what_was_found(rig):
    with pytest.raises(skeleton.MappingError, match=r"not a biped: found \d limb chain end.*"
                                                    r"'head'.*missing legs hanging below"):
        map_zoo_rig(rig)


def test_single_chain_is_refused():
    with pytest.raises(skeleton.MappingError,
                       match=r"not a biped: found 1 limb chain end.*'chain_11'.*missing branches"):
        map_zoo_rig(rig_zoo.single_chain())


def test_legless_rig_is_refused():
    rig = rig_zoo.zoo_rig(rig_zoo.CONVENTIONS[0])
    keep = [i for i, n in enumerate(rig.names) if "Leg" not in n and "Foot" not in n
            and "Toe" not in n]
    index = {old: k for k, old in enumerate(keep)}
    parents = [index.get(rig.parents[i], -1) for i in keep]
    with pytest.raises(skeleton.MappingError, match="found 3 limb chain end"):
        rig_mapping.map_rig([rig.names[i] for i in keep], parents, rig.heads[keep], rig.tails[keep])


# ---- presets ---------------------------------------------------------------------------------
def test_preset_round_trip_and_namespace_tolerant_fit(tmp_path):
    rig = rig_zoo.zoo_rig(rig_zoo.CONVENTIONS[0])                 # mixamorig: names
    path = tmp_path / "mine.json"
    rig_presets.save_preset(str(path), rig.truth, "my rig")
    name, joints = rig_presets.load_preset(str(path))
    assert name == "my rig" and joints == rig.truth
    renamed = [n.replace("mixamorig:", "Armature|mixamorig1:") for n in rig.names]
    fitted = rig_presets.fit_preset(joints, renamed)
    assert fitted == {j: b.replace("mixamorig:", "Armature|mixamorig1:")
                      for j, b in rig.truth.items()}


def test_bad_presets_say_what_is_wrong(tmp_path):
    bad = tmp_path / "bad.json"
    bad.write_text("{not json")
    with pytest.raises(skeleton.MappingError, match="not valid JSON"):
        rig_presets.load_preset(str(bad))
    bad.write_text(json.dumps({"joints": {"hips": "Hips", "elbow_x": "E"}}))
    with pytest.raises(skeleton.MappingError, match="unknown joint.*elbow_x"):
        rig_presets.load_preset(str(bad))
    with pytest.raises(skeleton.MappingError, match="cannot read"):
        rig_presets.load_preset(str(tmp_path / "missing.json"))
    with pytest.raises(skeleton.MappingError, match=r"does not have: hips \('Nope'\)"):
        rig_presets.fit_preset(dict(rig_zoo.zoo_rig(rig_zoo.CONVENTIONS[0]).truth, hips="Nope"),
                               rig_zoo.zoo_rig(rig_zoo.CONVENTIONS[0]).names)


def test_shipped_presets_cover_the_families_and_fit_their_zoo_rigs():
    shipped = rig_presets.shipped_presets()
    assert {"mixamo", "rigify_def", "unreal_ue4", "unreal_ue5", "reallusion_cc", "daz_genesis8",
            "daz_genesis9", "vrm_vroid", "makehuman_default", "blender_metarig",
            "cmu_cmuconvert", "cmu_original", "bandai_namco", "human36m", "smpl"} <= set(shipped)
    fitted = set()
    for spec in rig_zoo.CONVENTIONS:
        preset = PRESET_OF.get(spec["id"], spec["id"])
        if preset in shipped:
            rig = rig_zoo.zoo_rig(spec)
            assert rig_presets.fit_preset(rig_presets.load_preset(shipped[preset])[1],
                                          rig.names) == rig.truth, spec["id"]
            fitted.add(preset)
    assert fitted == set(shipped)


# ---- Blender armatures -----------------------------------------------------------------------
def build_armature(rig, name="ZooRig"):
    """A Blender armature object of a zoo rig (armature space = the rig's space)."""
    arm = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, arm)
    bpy.context.scene.collection.objects.link(obj)
    activate(obj)
    bpy.ops.object.mode_set(mode='EDIT')
    for k, bone in enumerate(rig.names):
        eb = arm.edit_bones.new(bone)
        eb.head, eb.tail = rig.heads[k], rig.tails[k]
        if np.linalg.norm(rig.tails[k] - rig.heads[k]) < 1e-6:
            eb.tail = rig.heads[k] + np.array([0.0, 0.0, 0.01])
        eb.use_deform = bool(rig.deform[k])
        if rig.parents[k] >= 0:
            eb.parent = arm.edit_bones[rig.names[rig.parents[k]]]
    bpy.ops.object.mode_set(mode='OBJECT')
    return obj


@pytest.mark.parametrize("conv", ["rigify_def", "unreal_ue4", "game_tilted", "daz_genesis8"])
def test_auto_map_operator_stores_the_table(empty_scene, conv):
    spec = next(s for s in rig_zoo.CONVENTIONS if s["id"] == conv)
    for rig in (rig_zoo.zoo_rig(spec), rig_zoo.anonymised(rig_zoo.zoo_rig(spec))):
        obj = build_armature(rig, rig.name)
        assert bpy.ops.deftnet.auto_map() == {'FINISHED'}
        rows = obj.deftnet.mapping
        assert [r.joint for r in rows] == list(JOINTS)
        assert {r.joint: r.bone for r in rows} == rig.truth
        assert all(0.0 < r.confidence <= 1.0 and not r.guessed for r in rows)
        assert obj.deftnet.mapping_confidence == ("high" if rig.name == conv else "medium")


def test_auto_map_refuses_a_quadruped_in_one_line(empty_scene):
    build_armature(rig_zoo.quadruped())
    with pytest.raises(RuntimeError, match="not a biped"):
        bpy.ops.deftnet.auto_map()


@pytest.mark.parametrize("name", sorted(f for f in os.listdir(SAMPLE_RIGS) if f.endswith(".blend")))
def test_sample_rigs_map_high(name):
    """High confidence, and the exact-name profiles' joints, except that the chest is always
    the bone the clavicles hang from (those profiles took Mixamo's Spine1 by a tie)."""
    obj = open_sample_rig(name)[0]
    found = pipeline.auto_mapping(obj)
    assert found.overall == "high", found.notes
    expected = skeleton.map_bones(obj.data.bones.keys())[1]
    expected["chest"] = obj.data.bones[found.bones["shoulder_l"]].parent.parent.name
    assert found.bones == expected


def test_edited_row_is_what_detection_uses(tmp_path):
    obj = open_sample_rig("metarig_walk.blend")[0]
    action = obj.animation_data.action
    assert bpy.ops.deftnet.auto_map() == {'FINISHED'}
    right = pipeline.detect(obj, action)
    row = next(r for r in obj.deftnet.mapping if r.joint == "ankle_r")
    row.bone = "foot.L"                           # a hand edit: now the left foot is tracked
    assert row.confidence == 1.0 and obj.deftnet.mapping_confidence == "edited"
    assert pipeline.foot_bones(obj) == ("foot.L", "toe.R", "thigh.R")
    assert not np.array_equal(pipeline.detect(obj, action), right)


def test_save_and_load_mapping_operators(tmp_path):
    obj = open_sample_rig("mixamo_walk.blend")[0]
    path = str(tmp_path / "mixamo_mapping.json")
    assert bpy.ops.deftnet.save_mapping(filepath=path) == {'FINISHED'}
    saved = rig_presets.load_preset(path)[1]
    assert saved == pipeline.auto_mapping(obj).bones
    obj.deftnet.mapping.clear()
    shipped = rig_presets.shipped_presets()["mixamo"]
    assert bpy.ops.deftnet.load_mapping(filepath=shipped) == {'FINISHED'}
    assert {r.joint: r.bone for r in obj.deftnet.mapping} == saved
    assert obj.deftnet.mapping_confidence == "preset"
    with pytest.raises(RuntimeError, match="does not have"):
        bpy.ops.deftnet.load_mapping(filepath=rig_presets.shipped_presets()["unreal_ue4"])
