"""The sample rigs end to end with the installed extension: detection against the known
heel strikes, retiming onto k*P (integer and tempo periods), poses at the contacts, unit and
continuous rotations, seamless loops, and a source action left bit-for-bit unchanged."""
import os

import bpy
import numpy as np
import pytest

from helpers import SAMPLE_RIGS, action_keys, installed
from helpers import SAMPLE_KNOWN as KNOWN, open_sample_rig as open_rig

anim_io = installed("blender.anim_io")
markers = installed("blender.markers")
pipeline = installed("blender.pipeline")
core_retime = installed("core.retime")
motion_mod = installed("core.motion")
quat = installed("core.quaternions")

RIGS = sorted(KNOWN)
POSITION_TOL = 1e-4          # metres; keys are float32


def world_positions(obj, action):
    motion, _ = anim_io.read_motion(obj, action)
    return motion, anim_io.world_joint_positions(obj, motion)


def snapshot(obj, action):
    """Everything of the source action a retime must not change."""
    keys = action_keys(action, obj)
    extra = {}
    for fc in anim_io.action_fcurves(action, obj):
        n = len(fc.keyframe_points)
        for prop in ("handle_left", "handle_right"):
            buf = np.empty(2 * n, dtype=np.float32)
            fc.keyframe_points.foreach_get(prop, buf)
            extra[(fc.data_path, fc.array_index, prop)] = buf.tobytes()
        interp = np.empty(n, dtype=np.int32)
        fc.keyframe_points.foreach_get("interpolation", interp)
        extra[(fc.data_path, fc.array_index, "interpolation")] = interp.tobytes()
        extra[(fc.data_path, fc.array_index, "modifiers")] = len(fc.modifiers)
    return (keys, extra, [(m.name, m.frame) for m in action.pose_markers],
            tuple(action.frame_range), action.use_frame_range, action.name)


@pytest.fixture(params=RIGS)
def rig(request):
    return open_rig(request.param)


def test_sample_rigs_are_small_and_carry_no_contact_markers():
    assert len(RIGS) >= 4
    for name in RIGS:
        assert os.path.getsize(os.path.join(SAMPLE_RIGS, name)) < 1024 * 1024
        obj, action, info = open_rig(name)
        assert len(markers.get_contacts(action)) == 0       # detection has to find them
        assert info["contacts"] == sorted(info["contacts"]) and len(info["contacts"]) >= 6
        cycles = np.diff(info["contacts"])
        assert np.ptp(cycles) >= 4, "sample walks must be irregular"


def test_rigs_use_varied_naming_and_rotation_modes():
    skeleton = installed("core.skeleton")
    profiles, modes = set(), set()
    for name in RIGS:
        obj, _, _ = open_rig(name)
        names = [b.name for b in obj.data.bones]
        profiles.add(skeleton.map_bones(names)[0])        # all 19 canonical joints map
        modes |= {pb.rotation_mode for pb in obj.pose.bones}
        assert obj.matrix_world == obj.matrix_world.Identity(4)
    assert len(profiles) >= 3, profiles
    assert {'QUATERNION', 'AXIS_ANGLE', 'XYZ', 'YZX'} <= modes, modes


def test_reader_fk_matches_blender_pose(rig):
    """The add-on's numpy FK of the sample actions equals Blender's own evaluation."""
    obj, action, info = rig
    motion, world = world_positions(obj, action)
    mw = np.array(obj.matrix_world)
    scene = bpy.context.scene
    for frame in info["contacts"][::2] + [int(motion.frames[-1])]:
        scene.frame_set(frame)
        blender = np.array([mw[:3, :3] @ np.array(obj.pose.bones[n].head) + mw[:3, 3]
                            for n in motion.bone_names])
        assert np.abs(blender - world[frame - int(motion.frame_start)]).max() < POSITION_TOL


def test_detection_within_one_frame_of_known_contacts(rig):
    obj, action, info = rig
    found = pipeline.detect(obj, action)
    known = np.array(info["contacts"])
    assert len(found) == len(known), (list(found), list(known))
    assert np.abs(found - known).max() <= 1, (list(found), list(known))


def _retime(obj, action, contacts, **kw):
    markers.set_contacts(action, contacts)
    before = snapshot(obj, action)
    new_action, slot, result = pipeline.retime(obj, action, **kw)
    assert snapshot(obj, action) == before, "source action changed"
    return new_action, slot, result


@pytest.mark.parametrize("mode,period", [("MEDIAN", None), ("FRAMES", 24)])
def test_retime_puts_contacts_on_k_period_with_source_poses(rig, mode, period):
    obj, action, info = rig
    known = info["contacts"]
    new_action, slot, result = _retime(obj, action, known, period_mode=mode, period=period)
    p = result.period
    if mode == "MEDIAN":
        assert p == float(np.floor(np.median(np.diff(known)) + 0.5))
    else:
        assert p == 24.0
    start = known[0]
    expected = start + p * np.arange(len(known))
    assert np.array_equal(result.contacts, expected)
    assert list(markers.get_contacts(new_action)) == list(expected.astype(int))
    assert new_action.name == f"{action.name}.periodic"
    assert anim_io.action_frame_range(new_action) == (start, int(expected[-1]))
    src_motion, src = world_positions(obj, action)
    out_motion, out = world_positions(obj, new_action)
    for c_src, c_out in zip(known, expected.astype(int)):
        diff = out[c_out - int(out_motion.frame_start)] - src[c_src - int(src_motion.frame_start)]
        assert np.abs(diff).max() < POSITION_TOL
    # and Blender's own evaluation of the new action agrees at the contacts
    anim_io.assign_action(obj, new_action, slot)
    scene = bpy.context.scene
    for c_src, c_out in list(zip(known, expected.astype(int)))[::3]:
        scene.frame_set(int(c_out))
        heads = np.array([np.array(obj.pose.bones[n].head) for n in out_motion.bone_names])
        assert np.abs(heads - src[c_src - int(src_motion.frame_start)]).max() < POSITION_TOL


def _key_values(fc):
    co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
    fc.keyframe_points.foreach_get("co", co)
    return co.reshape(-1, 2)[:, 1].astype(np.float64)


def test_output_rotations_unit_and_continuous(rig):
    obj, action, info = rig
    new_action, _, _ = _retime(obj, action, info["contacts"], period_mode="FRAMES", period=27)
    channels = {}
    for fc in anim_io.action_fcurves(new_action, obj):
        channels.setdefault(fc.data_path, {})[fc.array_index] = _key_values(fc)
    checked = 0
    for path, comps in channels.items():
        if path.endswith("rotation_quaternion"):
            q = np.stack([comps[i] for i in range(4)], axis=1)
            assert np.abs(np.linalg.norm(q, axis=1) - 1.0).max() < 1e-5, path
            assert (np.sum(q[1:] * q[:-1], axis=1) > 0.9).all(), path      # no flips, no jumps
            checked += 1
        elif path.endswith("rotation_euler"):
            e = np.stack([comps[i] for i in range(3)], axis=1)
            assert np.abs(np.diff(e, axis=0)).max() < 0.5, path
        elif path.endswith("rotation_axis_angle"):
            aa = np.stack([comps[i] for i in range(4)], axis=1)
            assert np.abs(np.linalg.norm(aa[:, 1:], axis=1) - 1.0).max() < 1e-5, path
    # every rotation, whatever its mode, as quaternions: unit and continuous
    motion, _ = anim_io.read_motion(obj, new_action)
    dots = np.sum(motion.rotations[1:] * motion.rotations[:-1], axis=-1)
    assert (dots > 0.9).all()
    if any(pb.rotation_mode == 'QUATERNION' for pb in obj.pose.bones):
        assert checked > 0


@pytest.mark.parametrize("bpm", [128.0, 97.0])
def test_bpm_contacts_within_half_a_frame_of_the_beat(rig, bpm):
    obj, action, info = rig
    known = info["contacts"]
    new_action, _, result = _retime(obj, action, known, period_mode="BPM", bpm=bpm,
                                    beats_per_cycle=2.0)
    fps = info["fps"]
    p = 2.0 * 60.0 * fps / bpm
    assert result.period == pytest.approx(p)
    grid = known[0] + p * np.arange(len(known))
    assert np.abs(result.contacts - grid).max() <= 0.5
    assert np.array_equal(markers.get_contacts(new_action), result.contacts.astype(int))
    src_motion, src = world_positions(obj, action)
    out_motion, out = world_positions(obj, new_action)
    for c_src, c_out in zip(known, result.contacts.astype(int)):
        diff = out[c_out - int(out_motion.frame_start)] - src[c_src - int(src_motion.frame_start)]
        assert np.abs(diff).max() < POSITION_TOL


@pytest.mark.parametrize("period", [22.5, 28.125, 31.3, 11.25 * 3])
def test_tempo_grid_does_not_drift_over_many_cycles(period):
    """Core retime over 400 cycles: every contact within half a frame of start + k*P."""
    n_cycles = 400
    src_contacts = np.cumsum(np.r_[5, 26 + (np.arange(n_cycles) * 7919) % 7])
    f = int(src_contacts[-1]) + 5
    rot = np.zeros((f, 1, 4))
    rot[..., 0] = 1.0
    motion = motion_mod.Motion(fps=30.0, bone_names=["root"], parents=[-1], rest=np.eye(4)[None],
                               lengths=np.ones(1), rotations=rot, locations=np.zeros((f, 1, 3)),
                               scales=np.ones((f, 1, 3)), frame_start=0.0)
    result = core_retime.retime_motion(motion, src_contacts, period)
    k = np.arange(n_cycles + 1)
    drift = result.contacts - (src_contacts[0] + k * period)
    assert np.abs(drift).max() <= 0.5
    assert np.array_equal(result.contacts, np.round(result.contacts))
    assert np.array_equal(result.source_times[(result.contacts - result.contacts[0]).astype(int)],
                          src_contacts.astype(float))


def test_loop_in_place_last_pose_equals_first(rig):
    obj, action, info = rig
    new_action, _, result = _retime(obj, action, info["contacts"], period_mode="MEDIAN",
                                    in_place=True, loop=True)
    _, out = world_positions(obj, new_action)
    assert np.abs(out[-1] - out[0]).max() < POSITION_TOL
    assert new_action.use_cyclic
    assert all(any(m.type == 'CYCLES' for m in fc.modifiers)
               for fc in anim_io.action_fcurves(new_action, obj))


def test_loop_with_progress_repeats_pose_shifted_horizontally(rig):
    obj, action, info = rig
    new_action, _, result = _retime(obj, action, info["contacts"], period_mode="MEDIAN",
                                    loop=True)
    _, out = world_positions(obj, new_action)
    shift = out[-1] - out[0]                       # one rigid horizontal translation
    assert np.abs(shift - shift[0]).max() < POSITION_TOL
    assert abs(shift[0, 2]) < POSITION_TOL
    if info["kind"] == "walk":
        assert np.linalg.norm(shift[0, :2]) > 0.5   # the walk keeps its forward progress
