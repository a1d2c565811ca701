"""Every clip of the shared real mocap imports, gets its right-foot contacts and retimes."""
import glob
import os

import bpy
import numpy as np
import pytest

from helpers import MOCAP, action_keys, activate, import_bvh, installed

pipeline = installed("blender.pipeline")
markers = installed("blender.markers")
anim_io = installed("blender.anim_io")
contacts_core = installed("core.contacts")
skeleton = installed("core.skeleton")
motion_core = installed("core.motion")

FILES = sorted(glob.glob(os.path.join(MOCAP, "*", "*.bvh")))
pytestmark = pytest.mark.skipif(not FILES, reason=f"no shared mocap found at {MOCAP}")


def _left_contacts(obj, motion):
    names = [b.name for b in obj.data.bones]
    mapping = skeleton.map_bones(names)[1]
    heads = motion_core.joint_positions(motion)
    found = contacts_core.detect_contacts(
        heads[:, motion.bone_index(mapping["ankle_l"])], heads[:, motion.bone_index(mapping["toe_l"])],
        motion.fps, up=pipeline.armature_up(obj),
        leg_length=pipeline.leg_length(obj, mapping["ankle_l"], mapping["hip_l"]))
    return found + motion.frame_start


@pytest.mark.parametrize("path", FILES, ids=[os.path.basename(p) for p in FILES])
def test_contacts_and_retime(empty_scene, path):
    obj = import_bvh(path)
    activate(obj)
    source = obj.animation_data.action
    right = pipeline.detect(obj, source)
    motion, _ = anim_io.read_motion(obj, source)
    left = _left_contacts(obj, motion)
    # one contact per right-foot step: the feet alternate, no doubles, no misses
    events = sorted([(f, "R") for f in right] + [(f, "L") for f in left])
    sequence = "".join(side for _, side in events)
    assert "RR" not in sequence and "LL" not in sequence, sequence
    cycles = np.diff(right)
    if len(cycles) >= 2:
        assert cycles.max() < 1.5 * np.median(cycles) and cycles.min() > 0.6 * np.median(cycles)
    markers.set_contacts(source, right)
    if len(right) < 2:
        # a clip shorter than two observed heel strikes (e.g. 1 s long): clear refusal
        assert len(left) <= 2 and motion.num_frames / motion.fps < 3.2
        with pytest.raises(RuntimeError, match="at least two contacts"):
            bpy.ops.deftnet.retime()
        return
    before = action_keys(source, obj)
    new, slot, result = pipeline.retime(obj, source)
    period = result.period
    assert np.array_equal(result.contacts, result.contacts[0] + period * np.arange(len(right)))
    assert list(markers.get_contacts(new)) == list(result.contacts)
    out, _ = anim_io.read_motion(obj, new)
    q = out.rotations
    assert np.allclose(np.linalg.norm(q, axis=-1), 1.0, atol=1e-5)
    assert np.all(np.sum(q[1:] * q[:-1], axis=-1) > 0.0)
    src_pos = anim_io.world_joint_positions(obj, motion)[(right - motion.frame_start).astype(int)]
    out_pos = anim_io.world_joint_positions(obj, out)[(result.contacts - out.frame_start).astype(int)]
    scale = np.ptp(src_pos.reshape(-1, 3), axis=0).max()
    assert np.abs(out_pos - src_pos).max() < 1e-4 * scale
    assert action_keys(source, obj) == before
