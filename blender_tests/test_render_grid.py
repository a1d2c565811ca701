"""Comparison grids on the committed sample rigs: a skeleton in every cell (pixel coverage
per cell), labels, the scene left as it was, clear errors, and the headless script (on a
.blend and on a BVH written from one)."""
import json
import os
import subprocess
import sys

import bpy
import numpy as np
import pytest

from ghost_fixtures import models_shipped, predictor as make_predictor
from helpers import ROOT, SAMPLE_RIG_INFO, SAMPLE_RIGS, installed, open_sample_rig

render = installed("blender.render")
ghosts = installed("blender.ghosts")
WALK = os.path.join(SAMPLE_RIGS, "metarig_walk.blend")      # 194 frames at 24 fps: DeFT fits
DANCE = os.path.join(SAMPLE_RIGS, "dance_step.blend")       # Bandai-Namco bone names


@pytest.fixture
def walker():
    arm = open_sample_rig("metarig_walk.blend")[0]
    ghosts.invalidate()
    make_predictor()
    yield arm
    ghosts.set_predictor(None)


@pytest.fixture
def dance_bvh(tmp_path):
    """The dance sample rig's action written as a BVH by Blender's exporter."""
    obj, _, info = open_sample_rig("dance_step.blend")
    path = str(tmp_path / "dance_step.bvh")
    assert bpy.ops.export_anim.bvh(filepath=path, frame_start=info["frame_range"][0],
                                   frame_end=info["frame_range"][1]) == {'FINISHED'}
    bpy.ops.wm.read_homefile(use_empty=True)
    return path


def snapshot():
    return {name: sorted(x.name for x in getattr(bpy.data, name))
            for name in ("scenes", "objects", "meshes", "curves", "cameras", "worlds",
                         "collections", "materials", "images", "actions")}


def pixels(path):
    img = bpy.data.images.load(path)
    try:
        w, h = img.size
        px = np.empty(w * h * 4, np.float32)
        img.pixels.foreach_get(px)
    finally:
        bpy.data.images.remove(img)
    return px.reshape(h, w, 4)[::-1]                   # top row first


def coverage(px, box):
    """Fraction of pixels in ``box`` (x0, y0, x1, y1; top-left origin) that are not background."""
    x0, y0, x1, y1 = box
    cell = px[y0:y1, x0:x1, :3]
    return float(np.mean(np.abs(cell - 1.0).max(axis=-1) > 0.1))


def check_cells(result, min_cov=0.004):
    px = pixels(result.path)
    assert px.shape[:2] == (result.size[1], result.size[0])
    covs = {cell: coverage(px, box) for cell, box in result.cells.items()}
    assert len(covs) == len(result.rows) * len(result.frames)
    assert all(c > min_cov for c in covs.values()), covs
    assert all(c < 0.5 for c in covs.values()), covs
    return covs


def test_original_vs_retimed_grid(walker, tmp_path):
    arm = walker
    before = snapshot()
    path = str(tmp_path / "fig2.png")
    result = render.render_grid(arm, arm.animation_data.action, path, rows="original,retimed")
    assert snapshot() == before
    assert result.rows == ["original", "retimed"] and len(result.frames) == 9
    check_cells(result)


def test_methods_grid_and_operator(walker, tmp_path):
    arm = walker
    before = snapshot()
    path = str(tmp_path / "methods.png")
    assert bpy.ops.deftnet.render_grid('EXEC_DEFAULT', filepath=path,
                                       rows="ground_truth,histrep,deftnet",
                                       frames="") == {'FINISHED'}
    assert snapshot() == before
    result = render.render_grid(arm, arm.animation_data.action, path,
                                rows="ground_truth,histrep,deftnet", frames=[131, 136, 141],
                                start=130)
    assert result.frames == [131, 136, 141] and result.start == 130
    check_cells(result)


@pytest.mark.parametrize("kwargs, message", [
    (dict(rows="original,bogus"), "unknown row"),
    (dict(rows="ground_truth,deftnet", start=10), "history too short"),
    (dict(rows="ground_truth,deftnet", start=130, frames=[200]), "outside the forecast"),
    (dict(rows="original", frames=[10000]), "outside the original"),
])
def test_bad_grid_input(walker, tmp_path, kwargs, message):
    arm = walker
    before = snapshot()
    with pytest.raises(render.GridError, match=message):
        render.render_grid(arm, arm.animation_data.action, str(tmp_path / "x.png"), **kwargs)
    assert snapshot() == before


def test_unwritable_output_is_cancelled(walker, tmp_path):
    before = snapshot()
    with pytest.raises(RuntimeError, match="Output folder does not exist"):
        bpy.ops.deftnet.render_grid('EXEC_DEFAULT', filepath=str(tmp_path / "no" / "x.png"),
                                    rows="original,retimed")
    ro = tmp_path / "ro"
    ro.mkdir()
    os.chmod(ro, 0o500)
    try:
        if not os.access(ro, os.W_OK):                # (root can write anywhere)
            with pytest.raises(RuntimeError, match="(?i)cannot be written"):
                bpy.ops.deftnet.render_grid('EXEC_DEFAULT', filepath=str(ro / "x.png"),
                                            rows="original,retimed")
    finally:
        os.chmod(ro, 0o700)
    assert snapshot() == before


def _script(tmp_path, *args):
    """Run scripts/render_grid.py as a user does (no user folder given): it must leave its
    temporary folders (Blender user folder, Blender's session folder) behind in no case."""
    temp = tmp_path / "temp"
    temp.mkdir(exist_ok=True)
    env = dict(os.environ, TMPDIR=str(temp))
    env.pop("BLENDER_USER_RESOURCES", None)
    proc = subprocess.run([sys.executable, os.path.join(ROOT, "scripts", "render_grid.py"), *args],
                          capture_output=True, text=True, env=env, timeout=300)
    assert not os.listdir(temp), (os.listdir(temp), proc.stderr)
    return proc


def test_script_renders_blend_and_bvh_and_fails_cleanly(tmp_path, dance_bvh):
    out = tmp_path / "grid.png"
    proc = _script(tmp_path, WALK, "--output", str(out), "--rows", "original,retimed",
                   "--frames", "40,50,60", "--layout", str(tmp_path / "grid.json"))
    assert proc.returncode == 0, proc.stdout + proc.stderr
    layout = json.loads((tmp_path / "grid.json").read_text())
    assert layout["rows"] == ["original", "retimed"] and layout["frames"] == [40, 50, 60]
    assert layout["start"] is None and len(layout["cells"]) == 6
    img = bpy.data.images.load(str(out))
    try:
        assert list(img.size) == layout["size"]
    finally:
        bpy.data.images.remove(img)
    assert all(0 <= c["box"][0] < c["box"][2] <= layout["size"][0] for c in layout["cells"])
    proc = _script(tmp_path, WALK, "--output", str(tmp_path / "missing" / "g.png"))
    assert proc.returncode == 2 and "the folder of --output does not exist" in proc.stderr
    proc = _script(tmp_path, str(tmp_path / "nothing.bvh"), "--output", str(out))
    assert proc.returncode == 1 and "not found" in proc.stderr
    proc = _script(tmp_path, WALK, "--output", str(out), "--rows", "nonsense")
    assert proc.returncode == 2 and "unknown row" in proc.stderr
    presets = os.path.join(ROOT, "deftnet_addon", "presets")
    proc = _script(tmp_path, DANCE, "--output", str(out), "--mapping", os.path.join(presets, "smpl.json"))
    assert proc.returncode == 1 and "does not have: hips ('Pelvis')" in proc.stderr
    out.unlink()
    proc = _script(tmp_path, dance_bvh, "--output", str(out), "--frames", "40,50",
                   "--mapping", os.path.join(presets, "bandai_namco.json"))
    assert proc.returncode == 0 and out.is_file(), proc.stdout + proc.stderr
    if not models_shipped():
        proc = _script(tmp_path, WALK, "--output", str(out), "--rows", "ground_truth,deftnet")
        assert proc.returncode == 1
        assert "model file missing" in proc.stderr or "onnxruntime is not available" in proc.stderr


@pytest.mark.parametrize("rig", sorted(SAMPLE_RIG_INFO))
def test_sample_rigs_show_ghosts_and_render(rig, tmp_path):
    arm, _, info = open_sample_rig(rig)
    ghosts.invalidate()
    make_predictor()
    try:
        scene = bpy.context.scene
        scene.frame_set(info["frame_range"][1] - 30)
        assert bpy.ops.deftnet.show_ghosts() == {'FINISHED'}
        visible = [o for o in ghosts.ghost_objects(scene).values() if not o.hide_viewport]
        assert len(visible) == 18, ghosts.readout()["messages"]
        before = snapshot()
        out = str(tmp_path / "g.png")
        try:
            result = render.render_grid(arm, arm.animation_data.action, out,
                                        rows="original,retimed,histrep,deftnet")
        except render.GridError as err:            # a short clip: DeFT's dual window is long
            assert "history too short for DeFT-Net" in str(err)
            assert snapshot() == before
            result = render.render_grid(arm, arm.animation_data.action, out,
                                        rows="original,retimed,histrep")
        assert snapshot() == before
        check_cells(result)
        ghosts.clear(scene)
    finally:
        ghosts.set_predictor(None)
