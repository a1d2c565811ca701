"""FBX, glTF and BVH in and out of ``batch_retime.py`` (and ``render_grid.py``): fixtures are
written here by Blender's own exporters from the sample rigs, retimed into every format,
re-imported and compared with the .blend result frame by frame."""
import json
import os
import shutil
import subprocess
import sys

import bpy
import numpy as np
import pytest

from helpers import ROOT, SAMPLE_RIGS, activate, installed, load_script

anim_io = installed("blender.anim_io")
exchange = installed("blender.exchange")
BATCH = os.path.join(ROOT, "scripts", "batch_retime.py")
GRID = os.path.join(ROOT, "scripts", "render_grid.py")


def run(tmp, script, *args):
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp / "user"))
    proc = subprocess.run([sys.executable, script, *map(str, args)], env=env,
                          capture_output=True, text=True, timeout=600)
    return proc.returncode, proc.stdout + proc.stderr


def _armature():
    return next(o for o in bpy.data.objects if o.type == 'ARMATURE')


def _export(rig, path, **options):
    """Export the armature of sample rig ``rig`` with Blender's own exporter for ``path``."""
    bpy.ops.wm.open_mainfile(filepath=os.path.join(SAMPLE_RIGS, rig), load_ui=False)
    obj = _armature()
    activate(obj)
    for setup in options.pop("setup", ()):
        setup(obj)
    if path.suffix == ".fbx":
        bpy.ops.export_scene.fbx(filepath=str(path), use_selection=True,
                                 object_types={'ARMATURE'}, add_leaf_bones=False, bake_anim=True,
                                 bake_anim_use_nla_strips=False, **options)
    else:
        bpy.ops.export_scene.gltf(filepath=str(path), export_format='GLB', use_selection=True,
                                  **options)
    bones = sorted(b.name for b in obj.data.bones)
    bpy.ops.wm.read_homefile(use_empty=True)
    return bones


def _second_take(obj):
    obj.animation_data.action.copy().name = "second_take"
    bpy.data.actions["second_take"].use_fake_user = True


@pytest.fixture(scope="module")
def fixtures(tmp_path_factory):
    """{name: (path, bone names)} of files written by Blender's exporters."""
    d = tmp_path_factory.mktemp("exchange_inputs")
    cm = lambda obj: setattr(bpy.context.scene.unit_settings, "scale_length", 0.01)
    return {
        # Mixamo-style: mixamorig: names, centimetre units (0.01 object scale on import), Y up
        "mixamo_fbx": (d / "mixamo_style.fbx", _export(
            "mixamo_walk.blend", d / "mixamo_style.fbx", apply_scale_options='FBX_SCALE_UNITS',
            axis_up='Y', bake_anim_use_all_actions=False, setup=[cm])),
        # Unreal-style: mannequin names, bones along X as Unreal's FBX pipeline writes them
        "unreal_fbx": (d / "unreal_style.fbx", _export(
            "unreal_walk.blend", d / "unreal_style.fbx", primary_bone_axis='X',
            secondary_bone_axis='-Y', bake_anim_use_all_actions=False)),
        "metarig_glb": (d / "metarig.glb", _export("metarig_walk.blend", d / "metarig.glb")),
        "two_takes_fbx": (d / "two_takes.fbx", _export(
            "mixamo_walk.blend", d / "two_takes.fbx", bake_anim_use_all_actions=True,
            setup=[_second_take])),
    }


def _periodic_world(path):
    """{periodic action name: world joint positions (F, B, 3)} and bone names of a result."""
    exchange.open_input(str(path))
    obj = _armature()
    out = {}
    actions = [a for a in bpy.data.actions if "periodic" in a.name] or list(bpy.data.actions)
    for action in actions:              # a BVH's one action is named after the file
        motion, _ = anim_io.read_motion(obj, action)
        out[action.name] = (anim_io.world_joint_positions(obj, motion), motion.bone_names)
    bpy.ops.wm.read_homefile(use_empty=True)
    return out


@pytest.mark.parametrize("source, fmt", [
    ("mixamo_fbx", "fbx"), ("unreal_fbx", "fbx"), ("metarig_glb", "glb"), ("mixamo_fbx", "glb"),
    ("mixamo_fbx", "bvh"), ("metarig_glb", "bvh"),
])
def test_retimed_file_reimports_equal_to_the_blend_result(tmp_path, fixtures, source, fmt):
    path, bones = fixtures[source]
    code, out = run(tmp_path, BATCH, path, "--output-dir", tmp_path / "blend", "--detect")
    assert code == 0, out
    code, out = run(tmp_path, BATCH, path, "--output-dir", tmp_path / fmt, "--detect",
                    "--output-format", fmt, "--report", tmp_path / "r.json")
    assert code == 0, out
    (entry,) = json.loads((tmp_path / "r.json").read_text())["results"]
    stem = path.stem
    assert entry["output"] == str(tmp_path / fmt / f"{stem}.{fmt}")
    assert sorted(os.listdir(tmp_path / fmt)) == sorted([f"{stem}.{fmt}", f"{stem}.contacts.json"])
    (want, want_bones), = _periodic_world(tmp_path / "blend" / f"{stem}.blend").values()
    (got, got_bones), = _periodic_world(entry["output"]).values()
    assert sorted(got_bones) == bones                       # names unchanged: drops back on
    size = np.ptp(want.reshape(-1, 3), axis=0).max()
    order = [got_bones.index(n) for n in want_bones]
    assert got.shape == want.shape                          # every frame, same length
    assert np.abs(got[:, order] - want).max() < 1e-4 * size
    sidecar = json.loads((tmp_path / fmt / f"{stem}.contacts.json").read_text())
    (clip,) = sidecar["actions"]
    first = clip["frames"][0]
    assert [c["frame"] for c in clip["contacts"]] == \
        [round(first + k * entry["period"]) for k in range(len(entry["contacts"]))]
    assert clip["contacts"][0]["time_s"] == 0.0
    assert clip["contacts"][1]["time_s"] == pytest.approx(entry["period"] / sidecar["fps"],
                                                          abs=1e-6)


def test_every_action_of_a_file_is_retimed_and_reported(tmp_path, fixtures):
    path, _ = fixtures["two_takes_fbx"]
    code, out = run(tmp_path, BATCH, path, "--output-dir", tmp_path, "--output-format", "fbx",
                    "--report", tmp_path / "r.json", "--detect")
    assert code == 0, out
    entries = json.loads((tmp_path / "r.json").read_text())["results"]
    assert len(entries) == 2 and all(e["ok"] for e in entries)
    assert len({e["source_action"] for e in entries}) == 2
    assert len(_periodic_world(tmp_path / "two_takes.fbx")) == 2
    code, out = run(tmp_path, BATCH, path, "--output-dir", tmp_path / "bvh", "--output-format",
                    "bvh", "--detect")
    assert code == 0, out
    bvhs = sorted(f for f in os.listdir(tmp_path / "bvh") if f.endswith(".bvh"))
    assert len(bvhs) == 2 and all(f.startswith("two_takes.") for f in bvhs), bvhs


def test_action_option_picks_one_and_names_a_missing_one(tmp_path, fixtures):
    path, _ = fixtures["two_takes_fbx"]
    exchange.open_input(str(path))
    take = next(a.name for a in bpy.data.actions if "second_take" in a.name)
    bpy.ops.wm.read_homefile(use_empty=True)
    code, out = run(tmp_path, BATCH, path, "--output-dir", tmp_path / "one", "--action", take,
                    "--report", tmp_path / "r.json", "--detect")
    assert code == 0, out
    (entry,) = json.loads((tmp_path / "r.json").read_text())["results"]
    assert entry["source_action"] == take
    code, out = run(tmp_path, BATCH, path, "--output-dir", tmp_path / "none", "--action", "run")
    assert code == 1 and "has no action named 'run'" in out, out


def test_keep_source_exports_source_beside_periodic(tmp_path, fixtures):
    path, _ = fixtures["metarig_glb"]
    code, out = run(tmp_path, BATCH, path, "--output-dir", tmp_path, "--output-format", "glb",
                    "--keep-source", "--detect")
    assert code == 0, out
    exchange.open_input(str(tmp_path / "metarig.glb"))
    names = sorted(a.name for a in bpy.data.actions)
    bpy.ops.wm.read_homefile(use_empty=True)
    assert len(names) == 2 and sum("periodic" in n for n in names) == 1, names


def test_gltf_frame_rate_comes_from_its_key_spacing(tmp_path, fixtures):
    path, _ = fixtures["metarig_glb"]                        # the metarig walk is 24 fps
    exchange.open_input(str(path))
    assert anim_io.scene_fps(bpy.context.scene) == pytest.approx(24.0)
    bpy.ops.wm.read_homefile(use_empty=True)
    mixamo = tmp_path / "mixamo.glb"
    _export("mixamo_walk.blend", mixamo)                      # 30 fps
    exchange.open_input(str(mixamo))
    assert anim_io.scene_fps(bpy.context.scene) == pytest.approx(30.0)
    bpy.ops.wm.read_homefile(use_empty=True)


def test_output_never_replaces_its_input(tmp_path, fixtures):
    src = tmp_path / "walk.fbx"
    shutil.copy(fixtures["unreal_fbx"][0], src)
    before = src.read_bytes()
    code, out = run(tmp_path, BATCH, src, "--output-dir", tmp_path, "--output-format", "fbx")
    assert code == 2 and "would overwrite an input" in out, out
    assert src.read_bytes() == before


def test_render_grid_reads_fbx_and_glb(tmp_path, fixtures):
    for name in ("unreal_fbx", "metarig_glb"):
        code, out = run(tmp_path, GRID, fixtures[name][0], "--output", tmp_path / f"{name}.png")
        assert code == 0, out
        assert (tmp_path / f"{name}.png").stat().st_size > 1000


def test_evaluate_scores_an_fbx_as_the_same_motion_in_bvh(tmp_path, fixtures):
    """evaluate.py reads FBX through Blender and BVH directly: one motion, one score."""
    bvh = installed("core.bvh")
    (tmp_path / "fbx").mkdir()
    (tmp_path / "bvh").mkdir()
    shutil.copy(fixtures["unreal_fbx"][0], tmp_path / "fbx" / "walk.fbx")
    exchange.open_input(str(fixtures["unreal_fbx"][0]))
    obj = _armature()
    out = tmp_path / "bvh" / "walk.bvh"
    exchange.export_motion(str(out), "bvh", [obj], [obj.animation_data.action])
    out.write_text(bvh.transform_bvh(out.read_text(), 100.0 * np.eye(3)))    # m -> cm, as BVH
    evaluate = load_script("evaluate")
    args = ["--models", "zero_velocity,constant_velocity", "--all-files", "--frames", "10"]
    from_bvh = evaluate.main(["--data", str(tmp_path / "bvh"), *args])
    from_fbx = evaluate.main(["--data", str(tmp_path / "fbx"), *args])
    bpy.ops.wm.read_homefile(use_empty=True)
    assert from_fbx["windows"] == from_bvh["windows"] > 0
    for model in ("zero_velocity", "constant_velocity"):
        np.testing.assert_allclose(from_fbx["mpjpe_mm"][model], from_bvh["mpjpe_mm"][model],
                                   rtol=1e-3)
