"""The core quaternion math against Blender's own (mathutils) as the reference."""
import numpy as np
import pytest
import mathutils

from helpers import installed, same_rotation

quat = installed("core.quaternions")


@pytest.mark.parametrize("order", ["XYZ", "XZY", "YXZ", "YZX", "ZXY", "ZYX"])
def test_euler_matches_mathutils(order):
    rng = np.random.default_rng(1)
    angles = rng.uniform(-3.0, 3.0, (40, 3))
    ours = quat.from_euler(angles, order)
    theirs = np.array([mathutils.Euler(a, order).to_quaternion() for a in angles])
    assert same_rotation(ours, theirs, 1e-6)
    assert same_rotation(quat.from_euler(quat.to_euler(ours, order), order), ours, 1e-9)


def test_matrix_axis_angle_expmap_round_trips():
    rng = np.random.default_rng(2)
    q = quat.normalize(rng.normal(size=(50, 4)))
    m = quat.to_matrix(q)
    ref = np.array([np.array(mathutils.Quaternion(x).to_matrix()) for x in q])
    assert np.abs(m - ref).max() < 1e-6
    assert same_rotation(quat.from_matrix(m), q, 1e-9)
    angle, axis = quat.to_axis_angle(q)
    assert same_rotation(quat.from_axis_angle(axis, angle), q, 1e-9)
    assert same_rotation(quat.from_expmap(quat.to_expmap(q)), q, 1e-9)
