"""Training/validation windows from BVH folders or Human3.6M (numpy; the add-on's own code).

BVH clips come from :mod:`deftnet_addon.core.mocap` (original, or re-timed on detected
contacts by the shared retimer) and are split by file-name patterns in ``models.json`` (by
person for CMU, by style for Bandai-Namco: its performers are not recorded). Human3.6M clips
come from :mod:`deftnet_addon.core.h36m_clips` in the paper's 22 joints, split by subject
(method.md A.6, C.3). Windows are built by :func:`deftnet_addon.core.windows.model_inputs`,
the function the add-on's predictor uses, on the canonical body for body-invariant models.
:func:`augmented_clips` adds the copies real users' data needs (tempo, joint placement,
optionally turning);
mirroring is done per batch by :class:`Mirror` in train.py.
"""
import ast
import copy
import dataclasses
import hashlib
import os
import pickle
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from _repo import ROOT                                         # noqa: E402  (deftnet_addon importable)

from deftnet_addon.core import h36m, h36m_clips, h36m_layout, mocap  # noqa: E402
from deftnet_addon.core.config import (CANONICAL_SKELETON, CycleTooShortError,  # noqa: E402
                                       history_shift, skeleton_of)
from deftnet_addon.core.features import resample                # noqa: E402
from deftnet_addon.core.skeleton import CANONICAL_JOINTS, LEFT_RIGHT_SWAP  # noqa: E402
from deftnet_addon.core.windows import model_inputs            # noqa: E402


def load_clips(data_dir, split, part, retimed, files=None, model_fps=25.0, log=print,
               cache=None):
    """Clips of one split ``part`` ('train', 'validation', 'test') under ``data_dir``.

    cache: a folder that keeps each file's clip between runs (reading, contact detection
    and re-timing take about 0.3 s a file), keyed by the file's path, size and time, the
    rate, the variant and the source of the add-on's core modules that make a clip
    (:func:`clip_sources`).
    """
    rels = files if files is not None else [r for r in mocap.list_bvh(data_dir)
                                            if mocap.split_of(r, split) == part]
    stamp = _code_stamp() if cache else None
    clips = []
    for rel in rels:
        path = os.path.join(data_dir, rel)
        kept = _cache_path(cache, path, retimed, model_fps, stamp) if cache else None
        if kept and os.path.isfile(kept):
            with open(kept, "rb") as fh:
                clip = pickle.load(fh)
        else:
            try:
                clip = mocap.load_bvh_clip(path, model_fps, retimed)
            except ValueError as exc:
                clip = str(exc)
            if kept:
                os.makedirs(cache, exist_ok=True)
                partial = f"{kept}.{os.getpid()}.part"         # two runs may fill one cache
                with open(partial, "wb") as fh:
                    pickle.dump(clip, fh)
                os.replace(partial, kept)
        if isinstance(clip, str):
            log(f"  skipped {rel}: {clip}")
        else:
            clips.append(clip)
    return clips


def clip_sources():
    """{module name: source bytes} of ``core.mocap`` and of every core module it imports,
    directly or not: the code that makes a clip."""
    core = os.path.dirname(os.path.abspath(mocap.__file__))
    sources, todo = {}, ["mocap"]
    while todo:
        name = todo.pop()
        path = os.path.join(core, f"{name}.py")
        if name in sources or not os.path.isfile(path):
            continue
        with open(path, "rb") as fh:
            sources[name] = fh.read()
        for node in ast.walk(ast.parse(sources[name])):
            if isinstance(node, ast.ImportFrom) and node.level == 1:
                todo += [node.module.split(".")[0]] if node.module else [a.name for a in node.names]
    return sources


def _code_stamp():
    """SHA-1 of :func:`clip_sources`: editing any other module keeps the cache."""
    digest = hashlib.sha1()
    for name, source in sorted(clip_sources().items()):
        digest.update(name.encode() + b"\0" + source + b"\0")
    return digest.hexdigest()


def _cache_path(cache, path, retimed, model_fps, stamp):
    key = hashlib.sha1(repr((os.path.abspath(path), os.path.getsize(path),
                             os.path.getmtime(path), retimed, model_fps, stamp)).encode())
    return os.path.join(cache, f"clip-{key.hexdigest()[:20]}.pickle")


def h36m_config(cfg, actions):
    """A copy of ``cfg`` for models of the paper's 22 H3.6M joints on ``actions``."""
    out = copy.deepcopy(cfg)
    out["skeleton"] = h36m_layout.SKELETON
    out["joints"] = list(h36m_layout.JOINTS)
    out["joint_indices_32"] = list(h36m_layout.USED)
    out["split"] = dict(h36m.split_for(actions), actions=list(actions),
                        about="Human3.6M subjects (method.md C.3 for walking+walkingtogether, "
                              "A.6 otherwise); rows 0, 2, 4, ... of the 50 Hz files")
    return out


def load_h36m_clips(data_dir, split, part, retimed, files=None, skeleton=None, anchors=None,
                    log=print):
    """Clips of the subjects of ``part`` in ``split`` (:func:`h36m_config`) under
    ``data_dir``; ``files`` (e.g. ``S1/walking_1.txt``) restricts them."""
    clips = h36m_clips.load_clips(data_dir, skeleton, split[part], split["actions"], anchors,
                                  retimed, h36m_layout.SKELETON, log)
    if files is not None:
        keep = {os.path.normpath(os.path.splitext(f)[0]).lower() for f in files}
        clips = {k: c for k, c in clips.items() if os.path.normpath(c.name).lower() in keep}
    return list(clips.values())


_J = {name: i for i, name in enumerate(CANONICAL_JOINTS)}
TEMPO_RANGE = (0.75, 1.25)          # speed factors of the tempo-warped copies
PLACEMENT_RANGE = 0.15              # spine/neck/hips joints slid by up to this share of a bone


def augmented_clips(clips, copies, rng, turn_rate=0.0):
    """``copies`` new clips per canonical-joint clip: each plays at a random speed in
    :data:`TEMPO_RANGE` (resampled, period scaled) and places the spine, neck and hips joints
    elsewhere along their chains, as other rigs do (one placement per copy: a rig is fixed).
    ``turn_rate`` > 0 (degrees per second) also turns each copy at a random constant rate up
    to that (:func:`turning`). Bone lengths, overall size and a fixed heading need no copies:
    the body-invariant model space and the model frame remove them exactly."""
    out = []
    for clip in clips:
        for k in range(copies):
            speed = float(rng.uniform(*TEMPO_RANGE))
            pos = resample(clip.positions, 25.0 * speed, 25.0, end_aligned=False)
            d_spine, d_neck, d_hips = rng.uniform(-PLACEMENT_RANGE, PLACEMENT_RANGE, 3)
            pos = pos.copy()
            hips, spine, chest = pos[:, _J["hips"]], pos[:, _J["spine"]], pos[:, _J["chest"]]
            neck, head = pos[:, _J["neck"]], pos[:, _J["head"]]
            pos[:, _J["spine"]] = spine + d_spine * (chest - hips)
            pos[:, _J["neck"]] = neck + d_neck * (head - chest)
            pos[:, _J["hips"]] = hips + d_hips * (spine - hips)
            if turn_rate > 0:
                pos = turning(pos, np.radians(rng.uniform(-turn_rate, turn_rate)) / 25.0)
            out.append(dataclasses.replace(
                clip, name=f"{clip.name}#aug{k}", positions=pos, period=clip.period / speed,
                contacts=clip.contacts / speed))
    return out


def turning(positions, per_frame):
    """Y-up positions (F, J, 3) of a performer who turns by ``per_frame`` radians more each
    frame: frame t's pose about the hips and its hips step are turned about +Y by t times
    that, so a straight walk becomes an arc of constant curvature (the feet slide by the
    turn's speed at their distance from the hips)."""
    p = np.asarray(positions, dtype=np.float64)
    angle = per_frame * np.arange(len(p))
    c, s = np.cos(angle)[:, None], np.sin(angle)[:, None]
    turn = lambda v: np.stack((c * v[..., 0] + s * v[..., 2], v[..., 1],
                               -s * v[..., 0] + c * v[..., 2]), axis=-1)
    hips = p[:, _J["hips"]]
    step = np.diff(hips, axis=0, prepend=hips[:1])
    path = hips[0] + np.cumsum(turn(step[:, None])[:, 0], axis=0)
    return path[:, None] + turn(p - hips[:, None])


class Mirror:
    """Left/right mirror of chosen windows of a batch of canonical-joint model features
    (B, N, channels: 3 per joint, one or two windows) and targets (B, L, J, 3): the joints'
    sides swap and x is negated; the model frame's heading, +Z, stays the same."""

    def __init__(self, channels):
        import torch
        per_window = 3 * len(CANONICAL_JOINTS)
        swap = np.array([3 * LEFT_RIGHT_SWAP[k] + a for k in range(len(CANONICAL_JOINTS))
                         for a in range(3)])
        self.index = torch.from_numpy(np.concatenate(
            [w * per_window + swap for w in range(channels // per_window)]))
        self.sign = torch.tensor([-1.0, 1.0, 1.0] * (channels // 3))
        self.joints = torch.tensor(LEFT_RIGHT_SWAP)
        self.sign3 = torch.tensor([-1.0, 1.0, 1.0])

    def __call__(self, x, y, flip):
        """Copies of ``x`` and ``y`` with the rows where ``flip`` (B,) is true mirrored."""
        x, y = x.clone(), y.clone()
        x[flip] = x[flip][..., self.index] * self.sign
        y[flip] = y[flip][:, :, self.joints] * self.sign3
        return x, y


def clip_windows(clip, n_input, n_output, kernel, model_cfg, stride=1, extra_future=0,
                 reframe=True, canonical_bones=None):
    """(inputs (W, N, D), targets (W, M+T, J, 3) in model mm, ends, shift) of one clip.

    targets hold the last ``kernel`` observed and the next ``n_output + extra_future``
    poses in each window's model frame (``reframe`` False: as they are, for H3.6M), on the
    canonical body when ``canonical_bones`` are given (body-invariant models).
    """
    dual = model_cfg.get("dual_window", False)
    if dual and not np.isfinite(clip.period):
        return None
    try:
        shift = history_shift(model_cfg, clip.period) if dual else None
    except CycleTooShortError:                          # a cycle shorter than the offset
        return None
    need = n_input + (shift or 0)
    fut = n_output + extra_future
    ends = mocap.window_ends(len(clip.positions), need, fut, stride)
    if len(ends) == 0:
        return None
    hist_idx = ends[:, None] - need + 1 + np.arange(need)[None, :]
    x, frame = model_inputs(clip.positions[hist_idx], n_input, shift, reframe=reframe,
                            canonical_bones=canonical_bones)
    tgt_idx = ends[:, None] - kernel + 1 + np.arange(kernel + fut)[None, :]
    y = frame.normalise(frame.yup_to_model(clip.positions[tgt_idx])).astype(np.float32)
    return x, y, ends, shift


def build_windows(clips, cfg, model_cfg, stride=1, extra_future=0, canonical_bones=None):
    """Stack the windows of many clips: dict of inputs, targets, clip index, end, shift."""
    xs, ys, cid, ends, shifts = [], [], [], [], []
    reframe = skeleton_of(cfg) == CANONICAL_SKELETON
    for i, clip in enumerate(clips):
        out = clip_windows(clip, cfg["input_frames"], cfg["output_frames"], cfg["kernel_size"],
                           model_cfg, stride, extra_future, reframe, canonical_bones)
        if out is None:
            continue
        x, y, e, s = out
        xs.append(x), ys.append(y), ends.append(e)
        cid.append(np.full(len(e), i)), shifts.append(np.full(len(e), -1 if s is None else s))
    if not xs:
        raise ValueError("no clip is long enough for a single window")
    return {"inputs": np.concatenate(xs), "targets": np.concatenate(ys),
            "clip": np.concatenate(cid), "end": np.concatenate(ends),
            "shift": np.concatenate(shifts)}
