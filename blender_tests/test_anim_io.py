"""Action I/O and forward kinematics against Blender's own pose evaluation."""
import os

import bpy
import numpy as np
import pytest

from helpers import MOCAP, activate, import_bvh, installed

anim_io = installed("blender.anim_io")
quat = installed("core.quaternions")

ROTATION_MODES = ['QUATERNION', 'XYZ', 'ZXY', 'YZX', 'AXIS_ANGLE', 'ZYX']


def _build_chain(name="Rig"):
    """Armature with one bone per rotation mode, rolled and tilted rest orientations."""
    data = bpy.data.armatures.new(name)
    obj = bpy.data.objects.new(name, data)
    bpy.context.scene.collection.objects.link(obj)
    activate(obj)
    bpy.ops.object.mode_set(mode='EDIT')
    parent = None
    head = np.zeros(3)
    rng = np.random.default_rng(3)
    for i, mode in enumerate(ROTATION_MODES):
        eb = data.edit_bones.new(f"bone{i}")
        eb.head = head
        head = head + rng.normal(size=3) * 0.3 + [0, 0, 0.4]
        eb.tail = head
        eb.roll = rng.uniform(-2, 2)
        eb.parent = parent
        eb.use_connect = i == 2
        parent = eb
    bpy.ops.object.mode_set(mode='OBJECT')
    for i, mode in enumerate(ROTATION_MODES):
        obj.pose.bones[f"bone{i}"].rotation_mode = mode
    obj.location = (1.0, -2.0, 0.5)
    obj.rotation_euler = (0.3, 0.0, 1.1)
    obj.scale = (1.5, 1.5, 1.5)
    return obj


def _key_random(obj, frames=12):
    rng = np.random.default_rng(4)
    for f in range(1, frames + 1):
        for pb in obj.pose.bones:
            if pb.rotation_mode == 'QUATERNION':
                pb.rotation_quaternion = quat.normalize(rng.normal(size=4))
                pb.keyframe_insert("rotation_quaternion", frame=f)
            elif pb.rotation_mode == 'AXIS_ANGLE':
                pb.rotation_axis_angle = [rng.uniform(-3, 3), *rng.normal(size=3)]
                pb.keyframe_insert("rotation_axis_angle", frame=f)
            else:
                pb.rotation_euler = rng.uniform(-3, 3, 3)
                pb.keyframe_insert("rotation_euler", frame=f)
            pb.location = rng.normal(size=3) * 0.1
            pb.keyframe_insert("location", frame=f)
        obj.pose.bones["bone3"].scale = rng.uniform(0.5, 1.5, 3)
        obj.pose.bones["bone3"].keyframe_insert("scale", frame=f)
    return obj.animation_data.action


def _blender_heads(obj, frames):
    mw = np.array(obj.matrix_world)
    out = []
    for f in frames:
        bpy.context.scene.frame_set(int(f))
        heads = np.array([pb.head for pb in obj.pose.bones])
        out.append(heads @ mw[:3, :3].T + mw[:3, 3])
    return np.array(out)


def test_fk_matches_blender_for_every_rotation_mode(empty_scene):
    obj = _build_chain()
    action = _key_random(obj)
    motion, animated = anim_io.read_motion(obj, action)
    assert motion.num_frames == 12
    assert set(animated["bone1"]) == {"rotation_euler", "location"}
    ours = anim_io.world_joint_positions(obj, motion)
    names = [pb.name for pb in obj.pose.bones]
    order = [motion.bone_names.index(n) for n in names]
    theirs = _blender_heads(obj, motion.frames)
    assert np.abs(ours[:, order] - theirs).max() < 1e-4


def test_write_action_round_trips_all_rotation_modes(empty_scene):
    obj = _build_chain()
    action = _key_random(obj)
    motion, animated = anim_io.read_motion(obj, action)
    new, slot = anim_io.write_action(obj, motion, animated, "copy")
    back, animated_back = anim_io.read_motion(obj, new)
    assert animated_back == animated
    same = np.minimum(np.abs(back.rotations - motion.rotations).max(-1),
                      np.abs(back.rotations + motion.rotations).max(-1))
    assert same.max() < 1e-5
    assert np.abs(back.locations - motion.locations).max() < 1e-6
    assert np.abs(back.scales - motion.scales).max() < 1e-6
    anim_io.assign_action(obj, new, slot)
    assert obj.animation_data.action == new
    positions = anim_io.world_joint_positions(obj, back)
    names = [pb.name for pb in obj.pose.bones]
    order = [back.bone_names.index(n) for n in names]
    assert np.abs(positions[:, order] - _blender_heads(obj, back.frames)).max() < 1e-4


@pytest.mark.skipif(bpy.app.version < (4, 4, 0), reason="slotted actions exist from Blender 4.4")
def test_reads_the_assigned_slot_not_the_first(empty_scene):
    first = _build_chain("First")
    action = _key_random(first)
    second = _build_chain("Second")
    motion, _ = anim_io.read_motion(first, action)
    # write the second object's channels into a second slot of the same action
    slot = action.slots.new(id_type='OBJECT', name="Second")
    bag = action.layers[0].strips[0].channelbag(slot, ensure=True)
    for fc in anim_io.action_fcurves(action, first):
        copy = bag.fcurves.new(fc.data_path, index=fc.array_index)
        copy.keyframe_points.add(len(fc.keyframe_points))
        co = np.empty(2 * len(fc.keyframe_points), dtype=np.float32)
        fc.keyframe_points.foreach_get("co", co)
        co[1::2] += 0.25
        copy.keyframe_points.foreach_set("co", co)
    anim_io.assign_action(second, action, slot)
    read_second, _ = anim_io.read_motion(second, action)
    read_first, _ = anim_io.read_motion(first, action)
    assert np.abs(read_first.locations - motion.locations).max() < 1e-9
    assert np.abs(read_second.locations - motion.locations - 0.25).max() < 1e-6


def test_missing_armature_and_action_messages(empty_scene):
    mesh = bpy.data.objects.new("Mesh", bpy.data.meshes.new("Mesh"))
    with pytest.raises(anim_io.AnimIOError, match="armature"):
        anim_io.read_motion(mesh)
    obj = _build_chain()
    with pytest.raises(anim_io.AnimIOError, match="no active action"):
        anim_io.read_motion(obj)


@pytest.mark.skipif(not os.path.isdir(MOCAP), reason=f"shared mocap folder not found at {MOCAP}")
@pytest.mark.parametrize("name", ["cmu_cc/007_01.bvh", "bandai_namco/dataset-2_walk_normal_001.bvh"])
def test_fk_matches_blender_on_imported_bvh(empty_scene, name):
    obj = import_bvh(os.path.join(MOCAP, name))
    motion, _ = anim_io.read_motion(obj)
    frames = [0, motion.num_frames // 2, motion.num_frames - 1]
    ours = anim_io.world_joint_positions(obj, motion)[frames]
    names = [pb.name for pb in obj.pose.bones]
    order = [motion.bone_names.index(n) for n in names]
    theirs = _blender_heads(obj, motion.frames[frames])
    scale = np.ptp(theirs.reshape(-1, 3), axis=0).max()
    assert np.abs(ours[:, order] - theirs).max() < 1e-5 * scale


def test_axis_angle_keys_stay_continuous_through_the_rest_pose(empty_scene):
    obj = _build_chain()
    action = _key_random(obj)
    motion, animated = anim_io.read_motion(obj, action)
    i = motion.bone_names.index("bone4")                     # the AXIS_ANGLE bone
    swing = np.linspace(-0.6, 0.6, motion.num_frames)        # passes through the rest pose
    motion.rotations[:, i] = quat.from_axis_angle(np.tile([[1.0, 0.0, 0.0]], (len(swing), 1)), swing)
    new, _ = anim_io.write_action(obj, motion, animated, "axis_angle")
    curves = [fc for fc in anim_io.action_fcurves(new, obj)
              if fc.data_path.endswith('["bone4"].rotation_axis_angle')]
    keys = np.array([[k.co[1] for k in fc.keyframe_points]
                     for fc in sorted(curves, key=lambda fc: fc.array_index)])
    assert np.abs(np.diff(keys, axis=1)).max() < 0.2
