"""Human3.6M exponential-map files (method.md A): reader, FK, split, test windows.

Files are ``S{s}/{action}_{subact}.txt``: comma-separated rows at 50 Hz of 99 floats (root
position mm, then 32 exp-map rotations, the root's first). Skeleton constants come from
``h36m_skeleton.json`` (offsets in mm, parents); the 22-joint layout is :mod:`.h36m_layout`.
FK uses row vectors as the release does; :func:`to_motion` gives the same poses as a
:class:`~.motion.Motion` (column-vector local rotation = exp-map of ``-r``) so the shared
retimer and canonical-joint code apply.
"""
import json
import os
import re
from collections.abc import Collection, Iterable
from typing import Any

import numpy as np
from numpy.typing import ArrayLike

from . import quaternions as quat
from .motion import Motion

ACTIONS = ("walking", "eating", "smoking", "discussion", "directions", "greeting", "phoning",
           "posing", "purchases", "sitting", "sittingdown", "takingphoto", "waiting",
           "walkingdog", "walkingtogether")
DEFT_ACTIONS = ("walking", "walkingtogether")
_SPLIT_ALL = {"train": ["S1", "S6", "S7", "S8", "S9"], "validation": ["S11"], "test": ["S5"]}
_SPLIT_DEFT = {"train": ["S11", "S6", "S7", "S8", "S9"], "validation": ["S1"], "test": ["S5"]}


def split_for(actions: Iterable[str]) -> dict[str, list[str]]:
    """Subjects of each part: the DeFT-Net fork's split for its two walking actions
    (method.md C.3), the original HistRep split otherwise (A.6)."""
    chosen = _SPLIT_DEFT if sorted(actions) == sorted(DEFT_ACTIONS) else _SPLIT_ALL
    return {part: list(subjects) for part, subjects in chosen.items()}


def find_skeleton(data_dir: str, explicit: str | None = None, fallback: str | None = None) -> str:
    """Path of ``h36m_skeleton.json``: ``explicit``, else beside or inside ``data_dir``,
    else ``fallback``; raises FileNotFoundError naming the places looked at."""
    tried = [explicit] if explicit else [
        os.path.join(os.path.dirname(os.path.abspath(data_dir)), "h36m_skeleton.json"),
        os.path.join(data_dir, "h36m_skeleton.json")] + ([fallback] if fallback else [])
    for path in tried:
        if os.path.isfile(path):
            return path
    raise FileNotFoundError("h36m_skeleton.json not found (tried " + ", ".join(tried) + ")")


def load_skeleton(path: str) -> dict[str, Any]:
    """Parsed skeleton JSON with numpy offsets (32, 3) and parents (32,)."""
    with open(path, "r", encoding="utf-8") as fh:
        sk = json.load(fh)
    sk["offsets"] = np.asarray(sk["offsets_mm"], dtype=np.float64)
    sk["parents_arr"] = np.asarray(sk["parents"], dtype=np.int64)
    return sk


def read_expmap(path: str) -> np.ndarray:
    """(F, 99) float64 rows of one file; raises ValueError on a malformed file."""
    rows = np.loadtxt(path, delimiter=",", dtype=np.float64, ndmin=2)
    if rows.shape[1] != 99:
        raise ValueError(f"{path}: expected 99 values a row, found {rows.shape[1]}")
    return rows


def list_files(root: str, subjects: Collection[str] | None = None,
               actions: Collection[str] = ACTIONS) -> dict[tuple[str, str, int], str]:
    """{(subject, action, subact): path} of the files present under ``root``."""
    out = {}
    pat = re.compile(r"^([a-z]+)_([12])\.txt$")
    for subj in sorted(os.listdir(root)):
        if not subj.startswith("S") or (subjects and subj not in subjects):
            continue
        for f in sorted(os.listdir(os.path.join(root, subj))):
            m = pat.match(f.lower())
            if m and m.group(1) in actions:
                out[(subj, m.group(1), int(m.group(2)))] = os.path.join(root, subj, f)
    return out


def _rodrigues(r):
    theta = np.linalg.norm(r, axis=-1, keepdims=True)
    k = r / (theta + 1e-7)
    kx, ky, kz = np.moveaxis(k, -1, 0)
    zero = np.zeros_like(kx)
    kmat = np.stack((np.stack((zero, -kz, ky), -1), np.stack((kz, zero, -kx), -1),
                     np.stack((-ky, kx, zero), -1)), -2)
    s, c = np.sin(theta)[..., None], np.cos(theta)[..., None]
    return np.eye(3) + s * kmat + (1 - c) * (kmat @ kmat)


def forward_kinematics(rows: ArrayLike, skeleton: dict[str, Any],
                       zero_root: bool = True) -> np.ndarray:
    """Joint positions (F, 32, 3) in mm (row-vector FK, method.md A.4), float32 like the logs."""
    rows = np.array(rows, dtype=np.float64)
    if zero_root:
        rows[:, :6] = 0.0
    f = len(rows)
    r = rows[:, 3:].reshape(f, 32, 3)
    rot = _rodrigues(r)                                    # (F, 32, 3, 3)
    par, off = skeleton["parents_arr"], skeleton["offsets"]
    pos = np.zeros((f, 32, 3))
    glob = np.zeros((f, 32, 3, 3))
    pos[:, 0] = rows[:, :3]
    glob[:, 0] = rot[:, 0]
    for i in range(1, 32):
        p = par[i]
        pos[:, i] = off[i] @ glob[:, p] + pos[:, p]
        glob[:, i] = rot[:, i] @ glob[:, p]
    return pos.astype(np.float32)


def to_motion(rows: ArrayLike, skeleton: dict[str, Any], fps: float = 50.0,
              zero_root: bool = True) -> Motion:
    """A Motion with the same FK as :func:`forward_kinematics` (Y up, mm)."""
    rows = np.array(rows, dtype=np.float64)
    if zero_root:
        rows[:, :6] = 0.0
    f = len(rows)
    par, off = skeleton["parents_arr"], skeleton["offsets"]
    heads = np.zeros((32, 3))
    for i in range(1, 32):
        heads[i] = heads[par[i]] + off[i]
    rest = np.tile(np.eye(4), (32, 1, 1))
    rest[:, :3, 3] = heads
    rotations = quat.make_continuous(quat.from_expmap(-rows[:, 3:].reshape(f, 32, 3)))
    locations = np.zeros((f, 32, 3))
    locations[:, 0] = rows[:, :3]
    return Motion(fps=float(fps), bone_names=list(skeleton["names"]), parents=par, rest=rest,
                  lengths=np.zeros(32), rotations=rotations, locations=locations,
                  scales=np.ones((f, 32, 3)))


def test_indices_256(n1: int, n2: int, history: int = 50,
                     seed: int = 1234567890) -> tuple[np.ndarray, np.ndarray]:
    """128 + 128 window starts for one action (``find_indices_256``, method.md A.7).

    n1, n2: 25 Hz lengths of subactions 1 and 2. Returns (starts1, starts2) with start =
    idx + 50 - history; a window spans ``history + T`` frames from its start.
    """
    rng = np.random.RandomState(seed)
    a, b = [], []
    for _ in range(128):
        a.append(rng.randint(16, n1 - 150))
        b.append(rng.randint(16, n2 - 150))
    return np.array(a) + 50 - history, np.array(b) + 50 - history

