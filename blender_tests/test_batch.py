"""``scripts/batch_retime.py`` as a subprocess (same interpreter and bpy wheel): the JSON
report, exit codes, progress lines, bad inputs that do not stop the batch, and output files
that hold the untouched source action next to the periodic one."""
import itertools
import json
import os
import shutil
import subprocess
import sys

import bpy
import numpy as np
import pytest

from helpers import (CMU_ORIGINAL, MOCAP, ROOT, SAMPLE_RIG_INFO, SAMPLE_RIGS, action_keys,
                     installed, write_cmu_original_bvh)

anim_io = installed("blender.anim_io")
markers = installed("blender.markers")

BATCH = os.path.join(ROOT, "scripts", "batch_retime.py")
BVH = os.path.join(MOCAP, "bandai_namco", "dataset-2_walk_normal_001.bvh")
needs_mocap = pytest.mark.skipif(not os.path.isfile(BVH), reason=f"shared mocap not found at {MOCAP}")
FIELDS = {"input", "ok", "error", "armature", "source_action", "action", "fps", "contacts",
          "cycle_lengths", "period", "frames", "output", "contacts_file", "mapping",
          "mapping_confidence", "contact_confidence", "left_contacts", "left_contact_confidence"}
CC_BVH = os.path.join(MOCAP, "cmu_cc", "007_02.bvh")


_RUNS = itertools.count(1)


def run_batch(tmp_path, *args, report=True):
    """Run the batch; returns ``(exit code, report or None, stdout + stderr)``."""
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user"))
    cmd = [sys.executable, BATCH, *map(str, args)]
    rep = tmp_path / f"report-{next(_RUNS)}.json"              # a report never exists yet
    if report:
        cmd += ["--report", str(rep)]
    proc = subprocess.run(cmd, env=env, capture_output=True, text=True, timeout=600)
    out = proc.stdout + proc.stderr
    data = json.loads(rep.read_text()) if report and rep.exists() else None
    if data is not None:
        for entry in data["results"]:
            assert set(entry) == FIELDS, entry
    return proc.returncode, data, out


def load_actions(path):
    """Append every action of ``path`` into the (empty) current file: {name in file: action}."""
    with bpy.data.libraries.load(path, link=False) as (src, dst):
        names = list(src.actions)
        dst.actions = list(names)
    return dict(zip(names, dst.actions))


def load_object(path, name):
    with bpy.data.libraries.load(path, link=False) as (src, dst):
        assert name in src.objects
        dst.objects = [name]
    return dst.objects[0]


def test_sample_rig_batch_keeps_source_and_adds_periodic_action(empty_scene, tmp_path):
    name = "mixamo_walk.blend"
    info = SAMPLE_RIG_INFO[name]
    code, report, out = run_batch(tmp_path, os.path.join(SAMPLE_RIGS, name),
                                  "--output-dir", tmp_path / "out")
    assert code == 0, out
    assert "[1/1] mixamo_walk.blend ... ok (5 cycles, P=" in out
    (entry,) = report["results"]
    assert entry["ok"] and entry["error"] is None
    assert entry["armature"] == info["armature"] and entry["source_action"] == info["action"]
    assert entry["action"] == info["action"] + ".periodic"
    assert entry["fps"] == info["fps"]
    assert np.abs(np.array(entry["contacts"]) - info["contacts"]).max() <= 1
    assert entry["cycle_lengths"] == list(np.diff(entry["contacts"]).astype(float))
    # both feet reported, a confidence in [0, 1] per detected contact
    halfway = 0.5 * (np.array(info["contacts"][:-1]) + info["contacts"][1:])
    left = np.array(entry["left_contacts"])
    inside = left[(left > info["contacts"][0]) & (left < info["contacts"][-1])]
    assert len(inside) == len(halfway) and np.abs(inside - halfway).max() <= 1
    for frames, conf in ((entry["contacts"], entry["contact_confidence"]),
                         (entry["left_contacts"], entry["left_contact_confidence"])):
        assert len(conf) == len(frames) and all(0.0 <= c <= 1.0 for c in conf)
    p = entry["period"]
    assert p == float(np.floor(np.median(entry["cycle_lengths"]) + 0.5))
    start = entry["contacts"][0]
    assert entry["frames"] == [start, start + int(p) * (len(entry["contacts"]) - 1)]
    output = tmp_path / "out" / "mixamo_walk.blend"
    assert entry["output"] == str(output) and output.is_file()
    # the output holds both actions; the source one is unchanged, key for key
    out_actions = load_actions(str(output))
    assert set(out_actions) >= {info["action"], entry["action"]}
    src_actions = load_actions(os.path.join(SAMPLE_RIGS, name))
    src, copy = src_actions[info["action"]], out_actions[info["action"]]
    assert action_keys(copy, None) == action_keys(src, None)
    assert len(copy.pose_markers) == 0                        # its markers untouched too
    periodic = out_actions[entry["action"]]
    grid = start + p * np.arange(len(entry["contacts"]))
    assert np.array_equal(markers.get_contacts(periodic), grid.astype(int))
    obj = load_object(str(output), info["armature"])
    assert obj.animation_data.action.name.startswith(entry["action"])


def test_existing_markers_are_used_unless_detect(empty_scene, tmp_path):
    name = "metarig_walk.blend"
    info = SAMPLE_RIG_INFO[name]
    bpy.ops.wm.open_mainfile(filepath=os.path.join(SAMPLE_RIGS, name), load_ui=False)
    marked = info["contacts"][1:]                            # not what detection finds
    markers.set_contacts(bpy.data.actions[info["action"]], marked)
    src = tmp_path / "marked.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(src), copy=True)
    code, report, out = run_batch(tmp_path, src, "--output-dir", tmp_path / "out")
    assert code == 0, out
    assert report["results"][0]["contacts"] == marked
    assert report["results"][0]["contact_confidence"] == [None] * len(marked)   # by hand
    assert len(report["results"][0]["left_contacts"]) >= len(marked) - 1       # detected
    code, report, out = run_batch(tmp_path, src, "--output-dir", tmp_path / "out2", "--detect")
    assert code == 0, out
    detected = report["results"][0]["contacts"]
    assert len(detected) == len(info["contacts"])
    assert np.abs(np.array(detected) - info["contacts"]).max() <= 1
    # the output's source action keeps its own markers, whatever contacts were used
    bpy.ops.wm.read_homefile(use_empty=True)
    source = load_actions(str(tmp_path / "out2" / "marked.blend"))[info["action"]]
    assert list(markers.get_contacts(source)) == marked


def test_contacts_bpm_loop_in_place(empty_scene, tmp_path):
    name = "dance_step.blend"
    info = SAMPLE_RIG_INFO[name]
    given = info["contacts"]
    code, report, out = run_batch(
        tmp_path, os.path.join(SAMPLE_RIGS, name), "--output-dir", tmp_path / "out",
        "--contacts", ",".join(map(str, given)), "--bpm", 128, "--beats-per-cycle", 2,
        "--loop", "--in-place", "--armature", info["armature"])
    assert code == 0, out
    (entry,) = report["results"]
    assert entry["contacts"] == given
    p = 2 * 60 * info["fps"] / 128
    assert entry["period"] == pytest.approx(p)
    periodic = load_actions(entry["output"])[entry["action"]]
    contacts = markers.get_contacts(periodic)
    grid = given[0] + p * np.arange(len(given))
    assert np.abs(contacts - grid).max() <= 0.5
    assert periodic.use_cyclic


@needs_mocap
def test_bvh_and_bad_inputs_do_not_stop_the_batch(empty_scene, tmp_path):
    broken_bvh = tmp_path / "broken.bvh"
    broken_bvh.write_text("HIERARCHY\nROOT Hips\n{\n  OFFSET 0 0\n")
    broken_blend = tmp_path / "broken_file.blend"      # not "broken": one output per stem
    broken_blend.write_bytes(b"BLENDER-v402" + os.urandom(4000))
    empty = tmp_path / "empty"
    empty.mkdir()
    no_armature = tmp_path / "no_armature.blend"
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.wm.save_as_mainfile(filepath=str(no_armature), copy=True)
    inputs = [BVH, broken_bvh, broken_blend, empty, tmp_path / "missing.bvh", no_armature,
              os.path.join(SAMPLE_RIGS, "unreal_walk.blend")]
    code, report, out = run_batch(tmp_path, *inputs, "--output-dir", tmp_path / "out")
    assert code == 1, out
    results = report["results"]
    assert [r["input"] for r in results] == [str(p) for p in inputs]
    ok = [r["ok"] for r in results]
    assert ok == [True, False, False, False, False, False, True], results
    bvh = results[0]
    stem = os.path.splitext(os.path.basename(BVH))[0]
    assert bvh["source_action"] and bvh["action"] == bvh["source_action"] + ".periodic"
    assert bvh["fps"] == pytest.approx(30.0, abs=0.01)       # Bandai-Namco clips are 30 fps
    assert len(bvh["contacts"]) >= 3 and bvh["output"] == str(tmp_path / "out" / f"{stem}.blend")
    errors = {os.path.basename(str(r["input"])): r["error"] for r in results if not r["ok"]}
    assert "not a readable .bvh file" in errors["broken.bvh"]
    assert "not a readable .blend file" in errors["broken_file.blend"]
    assert "folder holds no .blend, .bvh, .fbx, .glb, .gltf files" in errors["empty"]
    assert "file not found" in errors["missing.bvh"]
    assert "no armature" in errors["no_armature.blend"]
    for r in results:
        if not r["ok"]:
            assert "\n" not in r["error"] and r["output"] is None
    assert not (tmp_path / "out" / "broken.blend").exists()
    assert not (tmp_path / "out" / "broken_file.blend").exists()
    lines = [ln for ln in out.splitlines() if ln.startswith("[")]
    assert len(lines) == len(inputs)
    assert lines[0].startswith(f"[1/7] {os.path.basename(BVH)} ... ok (")
    assert lines[1].startswith("[2/7] broken.bvh ... FAILED: not a readable .bvh file")
    # the imported source action survives in the output next to the periodic one
    actions = load_actions(bvh["output"])
    assert {bvh["source_action"], bvh["action"]} <= set(actions)


def test_folder_input(empty_scene, tmp_path):
    folder = tmp_path / "rigs"
    folder.mkdir()
    for name in ("metarig_walk.blend", "dance_step.blend"):
        shutil.copy(os.path.join(SAMPLE_RIGS, name), folder / name)
    (folder / "notes.txt").write_text("ignored")
    code, report, out = run_batch(tmp_path, folder, "--output-dir", tmp_path / "out",
                                  "--period", 30)
    assert code == 0, out
    assert [os.path.basename(r["input"]) for r in report["results"]] == \
        ["dance_step.blend", "metarig_walk.blend"]
    assert all(r["period"] == 30.0 for r in report["results"])
    assert sorted(os.listdir(tmp_path / "out")) == ["dance_step.blend", "metarig_walk.blend"]


@pytest.mark.parametrize("args", [
    [],                                                        # no input, no --output-dir
    ["x.bvh"],                                                 # no --output-dir
    ["x.bvh", "--output-dir", "o", "--detect", "--contacts", "1,2"],
    ["x.bvh", "--output-dir", "o", "--period", "30", "--bpm", "120"],
    ["x.bvh", "--output-dir", "o", "--contacts", "a,b"],
    ["x.bvh", "--output-dir", "o", "--beats-per-cycle", "4"],
    ["x.bvh", "--output-dir", "o", "--bogus"],
])
def test_bad_usage_exits_2(tmp_path, args):
    code, report, out = run_batch(tmp_path, *args, report=False)
    assert code == 2, out
    (line,) = out.splitlines()                               # one line, no usage dump
    assert line.startswith("batch_retime.py: error: ") and line.endswith("(see --help)"), out


def test_in_blender_run_uses_the_installed_extension(empty_scene, tmp_path, capsys):
    """Run inside a Blender where the extension is enabled (this test session): the batch
    must use the installed package, not the repository copy."""
    sys.path.insert(0, os.path.join(ROOT, "scripts"))
    try:
        import batch_retime
    finally:
        sys.path.pop(0)
    report = tmp_path / "r.json"
    code = batch_retime.main([os.path.join(SAMPLE_RIGS, "unreal_walk.blend"), "--output-dir",
                              str(tmp_path / "out"), "--report", str(report), "--period", "28"])
    out = capsys.readouterr().out
    assert code == 0, out
    assert "using the installed extension bl_ext.user_default.deftnet" in out
    (entry,) = json.loads(report.read_text())["results"]
    assert entry["ok"] and entry["period"] == 28.0
    bpy.ops.wm.read_homefile(use_empty=True)


@pytest.mark.skipif(not os.path.isfile(CC_BVH), reason=f"shared mocap not found at {MOCAP}")
def test_cmu_original_naming_is_mapped_by_structure_and_detected(tmp_path):
    bvh_path = write_cmu_original_bvh(CC_BVH, tmp_path / "cmu_original_07_02.bvh")
    skeleton = installed("core.skeleton")
    with pytest.raises(skeleton.MappingError):            # exact-name profiles do not fit
        skeleton.map_bones(list(CMU_ORIGINAL.values()))
    code, report, out = run_batch(tmp_path, bvh_path, "--output-dir", tmp_path / "out",
                                  "--detect")
    assert code == 0, out
    (entry,) = report["results"]
    assert entry["ok"] and len(entry["contacts"]) >= 2, entry
    assert entry["mapping_confidence"] == "high"
    assert {j: entry["mapping"][j] for j in ("hips", "spine", "chest", "neck", "head")} == {
        "hips": "Pelvis", "spine": "lowerback", "chest": "Chest2", "neck": "lowerneck",
        "head": "Head"}
    for side, name in (("l", "Left"), ("r", "Right")):
        assert [entry["mapping"][f"{j}_{side}"] for j in ("shoulder", "elbow", "wrist", "hip",
                                                          "knee", "ankle", "toe")] == \
            [name + j for j in ("Shoulder", "Elbow", "Wrist", "Hip", "Knee", "Ankle", "Toe")]
    # the same contacts as the clip under its original Reallusion names
    code, original, out = run_batch(tmp_path, CC_BVH, "--output-dir", tmp_path / "out2",
                                    "--detect")
    assert code == 0, out
    assert original["results"][0]["contacts"] == entry["contacts"]


@pytest.mark.skipif(not os.path.isfile(CC_BVH), reason=f"shared mocap not found at {MOCAP}")
def test_mapping_option_is_used_and_reported(tmp_path):
    bvh_path = write_cmu_original_bvh(CC_BVH, tmp_path / "cmu_original_07_02.bvh")
    preset = os.path.join(ROOT, "deftnet_addon", "presets", "cmu_original.json")
    code, report, out = run_batch(tmp_path, bvh_path, "--output-dir", tmp_path / "out",
                                  "--detect", "--mapping", preset)
    assert code == 0, out
    (entry,) = report["results"]
    with open(preset) as fh:
        assert entry["mapping"] == json.load(fh)["joints"]
    assert entry["mapping_confidence"] == "preset"
    unreal = os.path.join(ROOT, "deftnet_addon", "presets", "unreal_ue4.json")
    code, report, out = run_batch(tmp_path, bvh_path, "--output-dir", tmp_path / "out3",
                                  "--detect", "--mapping", unreal)
    assert code == 1 and "does not have: spine ('spine_01')" in report["results"][0]["error"]
    code, _, out = run_batch(tmp_path, bvh_path, "--output-dir", tmp_path / "out4",
                             "--mapping", tmp_path / "none.json", report=False)
    assert code == 1 and "error: cannot read mapping file" in out
