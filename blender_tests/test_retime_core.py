"""Pure-core behaviour: slerp, retiming, contacts (also runs without Blender)."""
import numpy as np
import pytest

from helpers import installed, same_rotation

quat = installed("core.quaternions")
retime = installed("core.retime")
contacts = installed("core.contacts")
motion_mod = installed("core.motion")


def test_slerp_is_shortest_arc_and_unit():
    a = quat.from_axis_angle([0, 0, 1], 0.2)
    b = -quat.from_axis_angle([0, 0, 1], 1.0)            # same rotation, other hemisphere
    mid = quat.slerp(a, b, 0.5)
    assert abs(np.linalg.norm(mid) - 1.0) < 1e-12
    assert same_rotation(mid, quat.from_axis_angle([0, 0, 1], 0.6), 1e-9)


def test_make_continuous_removes_sign_flips():
    q = quat.from_axis_angle(np.tile([[0.0, 1.0, 0.0]], (20, 1)), np.linspace(0, 6, 20))
    q[5::3] *= -1
    c = quat.make_continuous(q)
    assert np.all(np.sum(c[1:] * c[:-1], axis=-1) > 0)
    assert same_rotation(c, q)


def test_period_modes_and_bad_values():
    c = np.array([10, 38, 64, 93, 119])
    assert retime.resolve_period(c, "MEDIAN") == 27.0
    assert retime.resolve_period(c, "FRAMES", frames=24) == 24.0
    assert retime.resolve_period(c, "BPM", bpm=128, beats_per_cycle=2, fps=24) == pytest.approx(22.5)
    for kwargs in ({"mode": "FRAMES", "frames": 1.5}, {"mode": "BPM", "bpm": 0, "fps": 24},
                   {"mode": "BPM", "bpm": -5, "fps": 24}, {"mode": "NOPE"}):
        with pytest.raises(retime.RetimeError):
            retime.resolve_period(c, **kwargs)


def test_bpm_boundaries_stay_on_the_beat_grid():
    period = 22.5
    bounds = retime.cycle_boundaries(400, period, start=1)
    exact = 1 + period * np.arange(401)
    assert np.all(bounds == np.round(bounds))
    assert np.abs(bounds - exact).max() <= 0.5
    assert set(np.diff(bounds)) == {22.0, 23.0}


def test_validate_contacts_messages():
    with pytest.raises(contacts.ContactError, match="at least two"):
        contacts.validate_contacts([5], 1, 100)
    with pytest.raises(contacts.ContactError, match="increasing"):
        contacts.validate_contacts([5, 30, 20], 1, 100)
    with pytest.raises(contacts.ContactError, match="inside"):
        contacts.validate_contacts([5, 130], 1, 100)


def _chain_motion(frames=120):
    """Two-bone chain with a swinging rotation and a moving root."""
    rest = np.tile(np.eye(4), (2, 1, 1))
    rest[1, :3, 3] = [0.0, 1.0, 0.0]
    t = np.arange(frames)
    rot = np.stack([quat.from_axis_angle([1, 0, 0], 0.8 * np.sin(t / 7.0)),
                    quat.from_axis_angle([0, 0, 1], 0.5 * np.cos(t / 5.0))], axis=1)
    loc = np.zeros((frames, 2, 3))
    loc[:, 0, 1] = 0.02 * t
    return motion_mod.Motion(fps=24.0, bone_names=["root", "tip"], parents=[-1, 0], rest=rest,
                             lengths=np.ones(2), rotations=rot, locations=loc,
                             scales=np.ones((frames, 2, 3)), frame_start=1.0)


def test_retime_contacts_land_on_period_and_keep_their_pose():
    m = _chain_motion()
    src = np.array([5, 31, 54, 83, 110])
    res = retime.retime_motion(m, src, 25.0, start=1)
    assert list(res.contacts) == [1, 26, 51, 76, 101]
    assert res.motion.num_frames == 101
    k = (res.contacts - res.motion.frame_start).astype(int)
    assert same_rotation(res.motion.rotations[k], m.rotations[src - 1], 1e-9)
    assert np.allclose(res.motion.locations[k], m.locations[src - 1])
    assert np.allclose(np.linalg.norm(res.motion.rotations, axis=-1), 1.0)
    assert np.all(np.sum(res.motion.rotations[1:] * res.motion.rotations[:-1], -1) > 0.9)


def test_retime_in_place_and_loop():
    m = _chain_motion()
    src = np.array([5, 31, 54, 83, 110])
    res = retime.retime_motion(m, src, 25.0, in_place=True, loop=True, up=(0, 0, 1))
    k = (res.contacts - res.motion.frame_start).astype(int)
    assert np.allclose(res.motion.locations[k, 0, 1], res.motion.locations[k[0], 0, 1])
    assert same_rotation(res.motion.rotations[-1], res.motion.rotations[0], 1e-9)
    assert np.allclose(res.motion.locations[-1], res.motion.locations[0])
    progress = retime.retime_motion(m, src, 25.0, loop=True, up=(0, 0, 1))
    assert progress.motion.locations[-1, 0, 1] > progress.motion.locations[0, 0, 1] + 1.0


def test_detect_contacts_on_a_synthetic_gait():
    fps, frames = 30.0, 300
    truth = [20, 52, 81, 115, 146, 178, 207, 240, 271]
    t = np.arange(frames, dtype=float)
    phase = np.interp(t, truth, np.arange(len(truth)))
    foot = np.zeros((frames, 3))
    cycle = phase % 1.0
    swing = np.clip((cycle - 0.6) / 0.4, 0, 1)
    step = np.floor(phase) + swing * swing * (3 - 2 * swing)
    foot[:, 1] = 1.4 * step
    foot[:, 2] = 0.08 + 0.15 * np.sin(np.pi * swing)
    found = contacts.detect_contacts(foot, None, fps, up=(0, 0, 1), leg_length=0.9)
    observed = truth[1:]          # the clip starts planted: no swing before the first one
    assert len(found) == len(observed)
    assert np.abs(found - np.array(observed)).max() <= 1
