"""Training/validation windows from BVH folders or Human3.6M (numpy; the add-on's own code).

BVH clips come from :mod:`deftnet_addon.core.mocap` (original, or re-timed on detected
contacts by the shared retimer) and are split by file-name patterns in ``models.json`` (by
person for CMU, by style for Bandai-Namco: its performers are not recorded). Human3.6M clips
come from :mod:`deftnet_addon.core.h36m_clips` in the paper's 22 joints, split by subject
(method.md A.6, C.3). Windows are built by :func:`deftnet_addon.core.windows.model_inputs`,
the function the add-on's predictor uses.
"""
import copy
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from _repo import ROOT                                         # noqa: E402  (deftnet_addon importable)

from deftnet_addon.core import h36m, h36m_clips, h36m_layout, mocap  # noqa: E402
from deftnet_addon.core.config import CANONICAL_SKELETON, history_shift, skeleton_of  # noqa: E402
from deftnet_addon.core.windows import model_inputs            # noqa: E402


def load_clips(data_dir, split, part, retimed, files=None, model_fps=25.0, log=print):
    """Clips of one split ``part`` ('train', 'validation', 'test') under ``data_dir``."""
    rels = files if files is not None else [r for r in mocap.list_bvh(data_dir)
                                            if mocap.split_of(r, split) == part]
    clips = []
    for rel in rels:
        try:
            clips.append(mocap.load_bvh_clip(os.path.join(data_dir, rel), model_fps, retimed))
        except ValueError as exc:
            log(f"  skipped {rel}: {exc}")
    return clips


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


def clip_windows(clip, n_input, n_output, kernel, model_cfg, stride=1, extra_future=0,
                 reframe=True):
    """(inputs (W, N, D), targets (W, M+T, J, 3) in model mm, ends, shift) of one clip.

    targets hold the last ``kernel`` observed and the next ``n_output + extra_future``
    poses in each window's model frame (``reframe`` False: as they are, for H3.6M).
    """
    dual = model_cfg.get("dual_window", False)
    if dual and not np.isfinite(clip.period):
        return None
    shift = history_shift(model_cfg, clip.period) if dual else None
    need = n_input + (shift or 0)
    fut = n_output + extra_future
    ends = mocap.window_ends(len(clip.positions), need, fut, stride)
    if len(ends) == 0:
        return None
    hist_idx = ends[:, None] - need + 1 + np.arange(need)[None, :]
    x, frame = model_inputs(clip.positions[hist_idx], n_input, shift, reframe=reframe)
    tgt_idx = ends[:, None] - kernel + 1 + np.arange(kernel + fut)[None, :]
    y = frame.yup_to_model(clip.positions[tgt_idx]).astype(np.float32)
    return x, y, ends, shift


def build_windows(clips, cfg, model_cfg, stride=1, extra_future=0):
    """Stack the windows of many clips: dict of inputs, targets, clip index, end, shift."""
    xs, ys, cid, ends, shifts = [], [], [], [], []
    reframe = skeleton_of(cfg) == CANONICAL_SKELETON
    for i, clip in enumerate(clips):
        out = clip_windows(clip, cfg["input_frames"], cfg["output_frames"], cfg["kernel_size"],
                           model_cfg, stride, extra_future, reframe)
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
