"""Training/validation windows from BVH folders (numpy; the add-on's own feature code).

Clips come from :mod:`deftnet_addon.core.mocap` (original, or re-timed on detected contacts
by the shared retimer) and are split by file-name patterns in ``models.json`` (by person
for CMU, by style for Bandai-Namco: its performers are not recorded). Windows are built by
:func:`deftnet_addon.core.windows.model_inputs`, the function the add-on's predictor uses.
"""
import os
import sys

import numpy as np

sys.path.insert(0, os.path.dirname(os.path.dirname(os.path.abspath(__file__))))
from _core_import import ROOT                                  # noqa: E402,F401  (stubs the add-on package)

from deftnet_addon.core import mocap                           # noqa: E402
from deftnet_addon.core.config import history_shift            # noqa: E402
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


def clip_windows(clip, n_input, n_output, kernel, model_cfg, stride=1, extra_future=0):
    """(inputs (W, N, D), targets (W, M+T, J, 3) in model mm, ends, shift) of one clip.

    targets hold the last ``kernel`` observed and the next ``n_output + extra_future``
    poses in each window's model frame.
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
    x, frame = model_inputs(clip.positions[hist_idx], n_input, shift)
    tgt_idx = ends[:, None] - kernel + 1 + np.arange(kernel + fut)[None, :]
    y = frame.yup_to_model(clip.positions[tgt_idx]).astype(np.float32)
    return x, y, ends, shift


def build_windows(clips, cfg, model_cfg, stride=1, extra_future=0):
    """Stack the windows of many clips: dict of inputs, targets, clip index, end, shift."""
    xs, ys, cid, ends, shifts = [], [], [], [], []
    for i, clip in enumerate(clips):
        out = clip_windows(clip, cfg["input_frames"], cfg["output_frames"], cfg["kernel_size"],
                           model_cfg, stride, extra_future)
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
