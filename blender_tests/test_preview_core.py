"""Pure helpers of the previews: stick-figure geometry, fading colours, offsets, units, MPJPE."""
import numpy as np
import pytest

from helpers import installed

preview = installed("core.preview")
skeleton = installed("core.skeleton")
P = skeleton.CANONICAL_PARENTS


def test_stick_vertices_match_topology_and_keep_joints():
    rng = np.random.default_rng(0)
    joints = rng.normal(size=(3, len(P), 3))
    n, edges, faces = preview.stick_topology(P, sides=4)
    v = preview.stick_vertices(joints, P, radius=0.02, sides=4)
    assert v.shape == (3, n, 3)
    np.testing.assert_array_equal(v[:, :len(P)], joints)
    assert len(edges) == len(P) - 1 and max(max(f) for f in faces) == n - 1
    bones = preview.bones_of(P)
    ring = v[0, len(P):len(P) + 8]                    # first bone: ring at head, ring at tail
    head, tail = joints[0, bones[0, 0]], joints[0, bones[0, 1]]
    np.testing.assert_allclose(np.linalg.norm(ring[:4] - head, axis=1), 0.02)
    np.testing.assert_allclose(np.linalg.norm(ring[4:] - tail, axis=1), 0.02)
    axis = (tail - head) / np.linalg.norm(tail - head)
    np.testing.assert_allclose((ring[:4] - head) @ axis, 0.0, atol=1e-12)
    # a zero-length or vertical bone stays finite
    flat = np.zeros((len(P), 3))
    assert np.isfinite(preview.stick_vertices(flat, P, 0.01)).all()
    up = np.zeros((len(P), 3))
    up[:, 2] = np.arange(len(P))
    assert np.isfinite(preview.stick_vertices(up, P, 0.01)).all()


def test_fade_colours_lighter_and_more_transparent_with_offset():
    c = preview.fade_colors((0.1, 0.4, 1.0), 6, fade=0.6)
    assert c.shape == (6, 4)
    np.testing.assert_allclose(c[0], (0.1, 0.4, 1.0, 1.0))
    assert np.all(np.diff(c[:, 3]) < 0) and np.all(np.diff(c[:, 0]) > 0)
    np.testing.assert_allclose(preview.fade_colors((0.2, 0.2, 0.2), 4, fade=0.0)[:, 3], 1.0)
    assert preview.fade_colors((1, 0, 0), 1).shape == (1, 4)


def test_offsets_sampling_and_mpjpe():
    np.testing.assert_array_equal(preview.ghost_offsets(24, 4), [4, 8, 12, 16, 20, 24])
    np.testing.assert_array_equal(preview.ghost_offsets(25, 25), [25])
    assert len(preview.ghost_offsets(0, 4)) == 0
    t = preview.offsets_to_source(10, [5, 25], source_fps=30, model_fps=25)
    np.testing.assert_allclose(t, [16.0, 40.0])
    x = np.arange(5, dtype=float)[:, None, None] * np.ones((1, 2, 3))
    values, valid = preview.sample_frames(x, [0.5, 3.25, 4.0, 4.5])
    np.testing.assert_allclose(values[:3, 0, 0], [0.5, 3.25, 4.0])
    assert valid.tolist() == [True, True, True, False]
    pred = np.zeros((2, 3, 3))
    truth = np.zeros((2, 3, 3))
    truth[1, :, 0] = 0.01                              # 1 cm in metres
    np.testing.assert_allclose(preview.mpjpe_per_offset(pred, truth, 1000.0), [0.0, 10.0])


@pytest.mark.parametrize("scale, unit", [(1.0, 1000.0), (100.0, 10.0), (1000.0, 1.0),
                                         (39.37, 25.4)])
def test_unit_guess_from_a_human_height(scale, unit):
    pose = np.zeros((4, len(P), 3))
    pose[..., 2] = np.linspace(0.0, 1.55, len(P)) * scale
    assert preview.guess_unit_to_mm(pose) == unit
