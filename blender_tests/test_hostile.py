"""Hostile but fair input against the scripts and operators: every case ends in a correct
result or in one clear line (exit 2 for usage, 1 for a bad input), never a traceback, and no
input file ever changes (sha256 before and after)."""
import contextlib
import hashlib
import json
import os
import resource
import shutil
import signal
import subprocess
import sys

import bpy
import numpy as np
import pytest

from helpers import ROOT, SAMPLE_RIGS, activate, installed

anim_io = installed("blender.anim_io")
markers = installed("blender.markers")
SCRIPTS = os.path.join(ROOT, "scripts")
RIG = os.path.join(SAMPLE_RIGS, "metarig_walk.blend")


# ---- running the scripts ------------------------------------------------------------------
def run(script, *args, tmp, preexec=None, prefs_scripts=False, env=None):
    """Run ``scripts/<script>``; returns ``(exit code, stdout + stderr)``. ``prefs_scripts``
    turns Blender's "Auto Run Python Scripts" preference on first, as a user may have it."""
    env = dict(os.environ, BLENDER_USER_RESOURCES=str(tmp / "user"), **(env or {}))
    path = os.path.join(SCRIPTS, script)
    if prefs_scripts:
        code = ("import sys, runpy, bpy; bpy.context.preferences.filepaths."
                "use_scripts_auto_execute = True; sys.argv = sys.argv[1:]; "
                "runpy.run_path(sys.argv[0], run_name='__main__')")
        cmd = [sys.executable, "-c", code, path]
    else:
        cmd = [sys.executable, path]
    proc = subprocess.run(cmd + [str(a) for a in args], env=env, capture_output=True, text=True,
                          timeout=600, preexec_fn=preexec)
    return proc.returncode, proc.stdout + proc.stderr


def one_error_line(out, prefix):
    """The single line of ``out`` that starts with ``prefix`` (no traceback anywhere)."""
    assert "Traceback" not in out, out
    lines = [ln for ln in out.splitlines() if ln.startswith(prefix)]
    assert len(lines) == 1, out
    return lines[0]


def sha256(path):
    with open(path, "rb") as fh:
        return hashlib.sha256(fh.read()).hexdigest()


@contextlib.contextmanager
def unchanged(*paths):
    """Assert that none of ``paths`` (files, or every file under folders) changes."""
    files = []
    for p in map(str, paths):
        files += [os.path.join(d, f) for d, _, fs in os.walk(p) for f in fs] \
            if os.path.isdir(p) else [p]
    before = {f: sha256(f) for f in files}
    yield
    assert {f: sha256(f) for f in files} == before


# ---- small disks and read-only folders ----------------------------------------------------
def _mount_tmpfs(folder, options):
    os.makedirs(folder, exist_ok=True)
    return subprocess.run(["mount", "-t", "tmpfs", "-o", options, "tmpfs", str(folder)],
                          capture_output=True).returncode == 0


def _file_size_limit(limit):
    """preexec_fn simulating a full disk: writes past ``limit`` bytes fail (EFBIG)."""
    def apply():
        signal.signal(signal.SIGXFSZ, signal.SIG_IGN)
        resource.setrlimit(resource.RLIMIT_FSIZE, (limit, resource.RLIM_INFINITY))
    return apply


@pytest.fixture
def full_disk(tmp_path):
    """(folder, preexec): a folder on a tiny tmpfs where the platform allows it, else a
    folder plus a process limit that makes every large write fail the same way."""
    folder = tmp_path / "small"
    if _mount_tmpfs(folder, "size=8k"):
        yield folder, None
        subprocess.run(["umount", str(folder)], check=False)
    else:
        yield folder, _file_size_limit(8 * 1024)


@pytest.fixture
def read_only_folder(tmp_path):
    folder = tmp_path / "readonly"
    if _mount_tmpfs(folder, "ro,size=64k"):
        yield folder
        subprocess.run(["umount", str(folder)], check=False)
    elif os.geteuid() != 0:
        folder.mkdir()
        folder.chmod(0o555)
        yield folder
        folder.chmod(0o755)
    else:
        pytest.skip("running as root without mount: no folder can be made read-only here")


# ---- hostile files, made with Blender ------------------------------------------------------
def _save(path):
    bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)


def _open_rig():
    bpy.ops.wm.open_mainfile(filepath=RIG, load_ui=False)
    return next(o for o in bpy.data.objects if o.type == 'ARMATURE')


def _poison_key(obj, value):
    """Set one key of the first animated bone rotation to ``value``; returns the bone."""
    curve = next(fc for fc in anim_io.action_fcurves(obj.animation_data.action, obj)
                 if "rotation" in fc.data_path)
    curve.keyframe_points[5].co[1] = value
    return curve.data_path.split('"')[1]


@pytest.fixture(scope="module")
def hostile(tmp_path_factory):
    """Folder of bad inputs: {case: path}, plus the poisoned bone names."""
    d = tmp_path_factory.mktemp("hostile")
    files = {}
    raw = open(RIG, "rb").read()
    files["truncated_blend"] = d / "truncated.blend"
    files["truncated_blend"].write_bytes(raw[:len(raw) // 3])
    files["empty_blend"] = d / "empty.blend"
    files["empty_blend"].write_bytes(b"")
    files["garbage_bvh"] = d / "garbage.bvh"
    files["garbage_bvh"].write_text("this is not a BVH file\n")
    files["fbx"] = d / "take.fbx"
    files["fbx"].write_bytes(b"Kaydara FBX Binary  \x00")
    files["glb"] = d / "clip.glb"
    files["glb"].write_bytes(b"glTF\x02\x00\x00\x00")
    files["obj"] = d / "mesh.obj"
    files["obj"].write_text("v 0 0 0\n")
    obj = _open_rig()
    activate(obj)
    bpy.ops.export_anim.bvh(filepath=str(d / "exported.bvh"), frame_start=1, frame_end=60)
    files["good_bvh"] = d / "exported.bvh"             # 60 frames of the sample walk
    text = files["good_bvh"].read_text()
    head, motion = text.split("MOTION\n")
    lines = motion.splitlines()
    files["truncated_bvh"] = d / "truncated_motion.bvh"
    files["truncated_bvh"].write_text(head + "MOTION\n" + "\n".join(lines[:20])[:-7])
    files["fast_bvh"] = d / "fast.bvh"
    files["fast_bvh"].write_text(head + "MOTION\n" + lines[0] + "\nFrame Time: 1e-9\n"
                                 + "\n".join(lines[2:]) + "\n")
    files["long_bvh"] = d / "long.bvh"                 # declares 5 million frames
    files["long_bvh"].write_text(head + "MOTION\nFrames: 5000000\n" + "\n".join(lines[1:]) + "\n")
    nan = lines[:]
    row = nan[9].split()
    row[4] = "nan"
    nan[9] = " ".join(row)
    files["nan_bvh"] = d / "nan.bvh"
    files["nan_bvh"].write_text(head + "MOTION\n" + "\n".join(nan) + "\n")
    bone = _poison_key(obj, float("nan"))
    files["nan_blend"] = d / "nan_keys.blend"
    _save(files["nan_blend"])
    _poison_key(obj, float("inf"))
    files["inf_blend"] = d / "inf_keys.blend"
    _save(files["inf_blend"])
    obj.animation_data.action = None
    files["no_action"] = d / "no_action.blend"
    _save(files["no_action"])
    bpy.ops.wm.read_homefile(use_empty=True)
    bpy.ops.mesh.primitive_cube_add()
    files["no_armature"] = d / "no_armature.blend"
    _save(files["no_armature"])
    # an armature linked from a library file
    library = d / "library.blend"
    shutil.copy(RIG, library)
    bpy.ops.wm.read_homefile(use_empty=True)
    with bpy.data.libraries.load(str(library), link=True) as (src, dst):
        dst.objects = [n for n in src.objects]
    for linked in dst.objects:
        bpy.context.scene.collection.objects.link(linked)
    files["linked"] = d / "linked.blend"
    _save(files["linked"])
    # a file whose registered Text script and load_post handler would write a file
    _open_rig()
    evil = bpy.data.texts.new("evil.py")
    flag = d / "scripts_ran"
    evil.write(f"import bpy\nopen({str(flag)!r}, 'w').write('ran')\n"
               f"def _h(*a):\n    open({str(flag)!r}, 'w').write('handler')\n"
               "bpy.app.handlers.load_post.append(_h)\n")
    evil.use_module = True
    files["scripted"] = d / "scripted.blend"
    _save(files["scripted"])
    bpy.ops.wm.read_homefile(use_empty=True)
    return {"dir": d, "files": files, "bone": bone, "flag": flag}


# ---- batch_retime: usage that would lose a file (exit 2, before any work) -----------------
def _usage(tmp, args, expect, script="batch_retime.py", guard=()):
    with unchanged(*guard):
        code, out = run(script, *args, tmp=tmp)
    assert code == 2, out
    line = one_error_line(out, f"{script}: error:")
    assert expect in line, line


def test_output_dir_equal_to_the_input_folder_is_refused(tmp_path):
    src = tmp_path / "walk.blend"
    shutil.copy(RIG, src)
    _usage(tmp_path, [src, "--output-dir", tmp_path], "would overwrite an input", guard=[src])


def test_two_inputs_with_one_stem_in_a_folder_are_refused(tmp_path, hostile):
    folder = tmp_path / "in"
    folder.mkdir()
    shutil.copy(RIG, folder / "walk.blend")
    shutil.copy(hostile["dir"] / "exported.bvh", folder / "walk.bvh")
    _usage(tmp_path, [folder, "--output-dir", tmp_path / "out"], "would both be written",
           guard=[folder])
    assert not (tmp_path / "out").exists()


def test_two_inputs_with_one_stem_from_two_folders_are_refused(tmp_path):
    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        shutil.copy(RIG, tmp_path / sub / "walk.blend")
    _usage(tmp_path, [tmp_path / "a" / "walk.blend", tmp_path / "b" / "walk.blend",
                      "--output-dir", tmp_path / "out"], "would both be written",
           guard=[tmp_path / "a", tmp_path / "b"])


def test_report_pointed_at_an_input_is_refused(tmp_path):
    src = tmp_path / "walk.blend"
    shutil.copy(RIG, src)
    _usage(tmp_path, [src, "--output-dir", tmp_path / "out", "--report", src],
           "would overwrite an input", guard=[src])


def test_report_that_is_a_folder_is_refused(tmp_path):
    (tmp_path / "rep").mkdir()
    _usage(tmp_path, [RIG, "--output-dir", tmp_path / "out", "--report", tmp_path / "rep"],
           "--report is a folder", guard=[RIG])


def test_output_dir_that_is_a_file_is_refused(tmp_path):
    (tmp_path / "file").write_text("x")
    _usage(tmp_path, [RIG, "--output-dir", tmp_path / "file"], "is a file", guard=[RIG])


def test_existing_output_needs_overwrite(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "metarig_walk.blend").write_text("an earlier result")
    _usage(tmp_path, [RIG, "--output-dir", out], "pass --overwrite", guard=[RIG, out])


def test_existing_report_needs_overwrite(tmp_path):
    (tmp_path / "r.json").write_text("{}")
    _usage(tmp_path, [RIG, "--output-dir", tmp_path / "out", "--report", tmp_path / "r.json"],
           "pass --overwrite", guard=[RIG, tmp_path / "r.json"])


def test_read_only_output_folder_is_refused(tmp_path, read_only_folder):
    _usage(tmp_path, [RIG, "--output-dir", read_only_folder], "not writable", guard=[RIG])


@pytest.mark.parametrize("args, expect", [
    (["--contacts", "inf,10"], "expected frame numbers"),
    (["--contacts", "nan,10"], "expected frame numbers"),
    (["--period", "inf"], "finite"),
    (["--period", "nan"], "finite"),
    (["--bpm=-inf"], "finite"),
    (["--bpm", "120", "--beats-per-cycle", "nan"], "finite"),
    (["--period", "abc"], "expected a number"),
])
def test_non_finite_numbers_are_usage_errors(tmp_path, args, expect):
    _usage(tmp_path, [RIG, "--output-dir", tmp_path / "out", *args], expect, guard=[RIG])
    assert not (tmp_path / "out").exists()


# ---- batch_retime: bad inputs (exit 1, the batch goes on, nothing written for them) -------
BAD_INPUTS = {
    "truncated_blend": "not a readable .blend file",
    "empty_blend": "not a readable .blend file",
    "garbage_bvh": "not a readable .bvh file",
    "truncated_bvh": "declares 60 frames but holds only",
    "fast_bvh": "the BVH has a frame rate of 1e+09 fps",
    "long_bvh": "the BVH has 5000000 frames; at most 200000",
    "nan_bvh": "NaN or infinite values in frame 8",
    "nan_blend": "NaN or infinite",
    "inf_blend": "NaN or infinite",
    "no_action": "no animated armature",
    "no_armature": "no armature in the file",
    "linked": "is linked from",
    "fbx": "not a readable .fbx file",
    "glb": "not a readable glTF file",
    "obj": "unsupported file type .obj",
}


@pytest.fixture(scope="module")
def bad_batch(hostile, tmp_path_factory):
    """One batch over every bad input and one good rig: (code, output, {stem: entry}, out)."""
    tmp = tmp_path_factory.mktemp("bad_batch")
    inputs = [hostile["files"][k] for k in BAD_INPUTS] + [RIG, tmp / "missing.blend"]
    with unchanged(hostile["dir"], RIG):
        code, out = run("batch_retime.py", *inputs, "--output-dir", tmp / "out",
                        "--report", tmp / "r.json", "--detect", tmp=tmp)
    entries = {os.path.splitext(os.path.basename(e["input"]))[0]: e
               for e in json.loads((tmp / "r.json").read_text())["results"]}
    return code, out, entries, tmp / "out"


@pytest.mark.parametrize("case", sorted(BAD_INPUTS))
def test_bad_input_fails_in_one_line_and_the_batch_goes_on(hostile, bad_batch, case):
    code, out, entries, out_dir = bad_batch
    stem = os.path.splitext(os.path.basename(hostile["files"][case]))[0]
    entry = entries[stem]
    assert code == 1 and not entry["ok"] and BAD_INPUTS[case] in entry["error"], entry
    assert "\n" not in entry["error"]
    line = one_error_line(out, f"[{list(entries).index(stem) + 1}/")
    assert "FAILED: " in line and BAD_INPUTS[case] in line, line
    assert not (out_dir / f"{stem}.blend").exists()


def test_bad_batch_still_retimes_the_good_rig_and_names_the_missing_file(bad_batch):
    code, out, entries, out_dir = bad_batch
    assert entries["metarig_walk"]["ok"], entries["metarig_walk"]
    assert "file not found" in entries["missing"]["error"]
    assert sorted(os.listdir(out_dir)) == ["metarig_walk.blend"]     # no temporaries left


def test_nan_keys_name_the_bone(hostile, bad_batch):
    _, _, entries, _ = bad_batch
    assert repr(hostile["bone"]) in entries["nan_keys"]["error"]


@pytest.mark.parametrize("args, expect", [
    (["--period", "1e5"], "more than 10x"),
    (["--period", "1e9"], "more than 10x"),
    (["--bpm", "1e-6"], "more than 10x"),
    (["--bpm", "1e9"], "at least 2 frames"),
    (["--period", "-5"], "at least 2 frames"),
    (["--bpm", "120", "--beats-per-cycle", "0"], "beats per cycle must be above 0"),
    (["--contacts", "5"], "at least two contacts"),
    (["--contacts", "5,100000"], "inside the action's frames"),
    (["--period", "1.5"], "period must be at least 2 frames"),
    (["--bpm", "0"], "tempo must be above 0 BPM"),
    (["--bpm", "-120"], "tempo must be above 0 BPM"),
    (["--contacts", "68,37,94"], "strictly increasing"),
    (["--armature", "Nobody"], "no armature named 'Nobody'"),
    (["--detect", "--foot", "no_such_bone"], "'no_such_bone' not found"),
])
def test_bad_settings_fail_the_input_in_one_line(tmp_path, args, expect):
    with unchanged(RIG):
        code, out = run("batch_retime.py", RIG, "--output-dir", tmp_path / "out", *args,
                        tmp=tmp_path)
    assert code == 1, out
    line = one_error_line(out, "[1/1] metarig_walk.blend ... FAILED: ")
    assert expect in line, line
    assert os.listdir(tmp_path / "out") == []


def test_untrusted_blend_scripts_never_run_even_with_auto_run_on(tmp_path, hostile):
    flag = hostile["flag"]
    assert not flag.exists()
    with unchanged(hostile["files"]["scripted"]):
        code, out = run("batch_retime.py", hostile["files"]["scripted"], "--output-dir",
                        tmp_path / "out", tmp=tmp_path, prefs_scripts=True)
        assert code == 0, out
        code, out = run("render_grid.py", hostile["files"]["scripted"], "--output",
                        tmp_path / "g.png", tmp=tmp_path, prefs_scripts=True)
        assert code == 0, out
    assert not flag.exists()
    # the control: the same file opened with scripts allowed does run them
    probe = ("import bpy, os, sys; bpy.ops.wm.open_mainfile(filepath=sys.argv[1], "
             "use_scripts=True); os._exit(0)")      # the 4.5 wheel hangs at exit after that
    subprocess.run([sys.executable, "-c", probe, str(hostile["files"]["scripted"])],
                   env=dict(os.environ, BLENDER_USER_RESOURCES=str(tmp_path / "user")),
                   capture_output=True, timeout=300)
    assert flag.exists()
    flag.unlink()


def test_full_disk_is_a_failure_and_leaves_no_broken_output(tmp_path, full_disk):
    folder, preexec = full_disk
    with unchanged(RIG):
        code, out = run("batch_retime.py", RIG, "--output-dir", folder, "--detect",
                        tmp=tmp_path, preexec=preexec)
    assert code == 1, out
    line = one_error_line(out, "[1/1] metarig_walk.blend ... FAILED: ")
    assert "saving" in line and "failed" in line, line
    assert os.listdir(folder) == []                            # nothing broken, no temporary


def test_stale_temporaries_of_killed_runs_are_removed(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    stale = [out / ".metarig_walk.deftnet-partial-4242.blend", out / "metarig_walk.blend@",
             out / ".metarig_walk.deftnet-partial-4242.blend@"]
    for path in stale:
        path.write_bytes(b"half a file")
    code, out_text = run("batch_retime.py", RIG, "--output-dir", out, tmp=tmp_path)
    assert code == 0, out_text
    assert sorted(os.listdir(out)) == ["metarig_walk.blend"]


# ---- render_grid ---------------------------------------------------------------------------
@pytest.mark.parametrize("args, expect", [
    (["--output", "/dev/full"], "must be a .png file"),
    (["--output", "{tmp}/missing/grid.png"], "does not exist"),
    (["--output", "{tmp}/g.png", "--layout", "{tmp}/missing/layout.json"], "does not exist"),
    (["--output", "{tmp}/g.png", "--layout", RIG], "would overwrite the input"),
    (["--output", "{tmp}/g.png", "--rows", "bogus"], "unknown row"),
])
def test_render_grid_usage_errors(tmp_path, args, expect):
    args = [a.replace("{tmp}", str(tmp_path)) for a in args]
    _usage(tmp_path, [RIG, *args], expect, script="render_grid.py", guard=[RIG])
    assert not (tmp_path / "g.png").exists()


def test_render_grid_bad_input_is_one_line(tmp_path, hostile):
    with unchanged(hostile["files"]["truncated_blend"]):
        code, out = run("render_grid.py", hostile["files"]["truncated_blend"], "--output",
                        tmp_path / "g.png", tmp=tmp_path)
    assert code == 1, out
    assert "not a readable .blend" in one_error_line(out, "render_grid.py: error:")


def test_render_grid_full_disk_is_a_failure_without_a_broken_png(tmp_path, full_disk):
    folder, preexec = full_disk
    with unchanged(RIG):
        code, out = run("render_grid.py", RIG, "--output", folder / "grid.png", tmp=tmp_path,
                        preexec=preexec)
    assert code == 1, out
    assert "could not be written" in one_error_line(out, "render_grid.py: error:")
    assert os.listdir(folder) == []


# ---- evaluate.py ---------------------------------------------------------------------------
def _onnxruntime_env():
    import onnxruntime
    return {"PYTHONPATH": os.path.dirname(os.path.dirname(onnxruntime.__file__))}


@pytest.mark.parametrize("args, expect", [
    (["--frames", "-5"], "at least 1"),
    (["--frames", "0"], "at least 1"),
    (["--models", ","], "names no model"),
    (["--stride", "0"], "at least 1"),
    (["--threads", "0"], "at least 1"),
    (["--models", "zero_velocity,bogus"], "unknown model"),
])
def test_evaluate_usage_errors(tmp_path, args, expect):
    _usage(tmp_path, ["--data", tmp_path, *args], expect, script="evaluate.py")


def test_evaluate_corrupt_onnx_is_one_line(tmp_path, hostile):
    models = tmp_path / "models"
    shutil.copytree(os.path.dirname(installed("core.config").MODELS_DIR + "/"), models,
                    ignore=shutil.ignore_patterns("*.onnx", "*.png"))
    (models / "histrep.onnx").write_bytes(b"\x08\x07 not a model")
    (tmp_path / "data").mkdir()
    shutil.copy(hostile["dir"] / "exported.bvh", tmp_path / "data")
    with unchanged(models, tmp_path / "data"):
        code, out = run("evaluate.py", "--data", tmp_path / "data", "--models", "histrep",
                        "--model-dir", models, "--all-files", tmp=tmp_path,
                        env=_onnxruntime_env())
    assert code == 1, out
    assert "corrupt or unreadable" in one_error_line(out, "evaluate.py: error:")


def test_evaluate_names_a_nan_clip_and_fails_in_one_line(tmp_path, hostile):
    (tmp_path / "data").mkdir()
    shutil.copy(hostile["files"]["nan_bvh"], tmp_path / "data")
    code, out = run("evaluate.py", "--data", tmp_path / "data", "--models", "zero_velocity",
                    "--all-files", tmp=tmp_path)
    assert code == 1, out
    assert "Traceback" not in out
    assert "skipped nan.bvh" in out and "NaN or infinite" in out, out


def test_evaluate_full_disk_leaves_no_broken_report_or_plot(tmp_path, full_disk, hostile):
    """``--report`` and ``--plot`` are written beside their final names, checked and renamed:
    on a full disk the run fails in one line and leaves nothing under the final names."""
    folder, preexec = full_disk
    (tmp_path / "data").mkdir()
    shutil.copy(hostile["files"]["good_bvh"], tmp_path / "data")
    common = ["evaluate.py", "--data", tmp_path / "data", "--models", "zero_velocity",
              "--frames", "10", "--all-files"]
    code, out = run(*common, "--report", tmp_path / "ok.json", tmp=tmp_path)
    assert code == 0, out
    assert json.loads((tmp_path / "ok.json").read_text())["windows"] > 0
    if preexec is None:                         # the tiny tmpfs: fill its two pages
        (folder / "filler").write_bytes(b"x" * 4097)
    else:                                       # a small picture still fits 8 KiB
        preexec = _file_size_limit(256)
    code, out = run(*common, "--plot", folder / "curves.png", tmp=tmp_path, preexec=preexec)
    assert code == 1, out
    assert "cannot write" in one_error_line(out, "evaluate.py: error:")
    assert [n for n in os.listdir(folder) if n != "filler"] == []   # no broken PNG, no temporary


# ---- operators -----------------------------------------------------------------------------
@pytest.fixture
def rig(empty_scene):
    obj = _open_rig()
    activate(obj)
    return obj


@pytest.mark.parametrize("settings, expect", [
    (dict(period_mode='FRAMES', period=1e9), "more than 10x"),
    (dict(period_mode='BPM', bpm=1e-6), "more than 10x"),
])
def test_retime_operator_refuses_absurd_periods_and_adds_nothing(rig, settings, expect):
    bpy.ops.deftnet.detect_contacts()
    actions = set(bpy.data.actions.keys())
    with pytest.raises(RuntimeError, match=expect):
        bpy.ops.deftnet.retime(**settings)
    assert set(bpy.data.actions.keys()) == actions


def test_detect_refuses_nan_keys_naming_the_bone(rig):
    bone = _poison_key(rig, float("nan"))
    with pytest.raises(RuntimeError, match=f"NaN or infinite .* {bone!r}"):
        bpy.ops.deftnet.detect_contacts()
    assert not len(markers.get_contacts(rig.animation_data.action))


def test_contacts_are_not_written_onto_a_linked_action(empty_scene, hostile):
    bpy.ops.wm.open_mainfile(filepath=str(hostile["files"]["linked"]), load_ui=False)
    obj = next(o for o in bpy.data.objects if o.type == 'ARMATURE')
    activate(obj)
    action = obj.animation_data.action
    before = len(action.pose_markers)
    with pytest.raises(RuntimeError, match="is linked from"):
        bpy.ops.deftnet.detect_contacts()
    with pytest.raises(RuntimeError, match="is linked from"):
        bpy.ops.deftnet.mark_contact()
    assert len(action.pose_markers) == before


# ---- render safety -------------------------------------------------------------------------
def test_headless_animation_render_with_ghosts_updates_them_every_frame(rig, tmp_path):
    ghosts = installed("blender.ghosts")
    scene = bpy.context.scene
    scene.frame_set(150)
    assert bpy.ops.deftnet.show_ghosts() == {'FINISHED'}
    ghost = next(o for o in ghosts.ghost_objects(scene).values() if not o.hide_viewport)
    seen = []

    def grab(*_args):
        co = np.empty(3 * len(ghost.data.vertices), dtype=np.float32)
        ghost.data.vertices.foreach_get("co", co)
        seen.append(co)

    if scene.camera is None:
        cam = bpy.data.objects.new("cam", bpy.data.cameras.new("cam"))
        scene.collection.objects.link(cam)
        scene.camera = cam
    scene.render.engine = 'BLENDER_WORKBENCH'
    scene.render.resolution_x, scene.render.resolution_y = 64, 48
    scene.render.filepath = str(tmp_path / "frame_####")
    scene.frame_start, scene.frame_end = 150, 152
    bpy.app.handlers.render_post.append(grab)
    try:
        bpy.ops.render.render(animation=True)
    finally:
        bpy.app.handlers.render_post.remove(grab)
    assert sorted(os.listdir(tmp_path)) == [f"frame_{f:04d}.png" for f in (150, 151, 152)]
    assert len(seen) == 3 and not np.allclose(seen[0], seen[1]) \
        and not np.allclose(seen[1], seen[2])
