"""Pure-numpy BVH reader returning a :class:`~.motion.Motion`.

Used by training, evaluation and benchmarks (the add-on imports BVH with Blender's own
importer). The skeleton keeps the file's axes and units (Y up, centimetres for both shared
sources). Every joint becomes one bone with an identity rest orientation whose rest head is
the accumulated OFFSETs, so a bone's basis rotation is the joint's local BVH rotation and its
basis location is the joint translation minus its OFFSET:

* root position channels are *added* to the OFFSET (standard BVH, CMU files);
* non-root position channels *replace* the OFFSET (Bandai-Namco files, where their values
  equal the OFFSETs and ``Hips`` carries the global translation).

Rotation channels listed ``Zrotation Yrotation Xrotation`` give ``R = Rz @ Ry @ Rx``, i.e.
Blender Euler order ``'XYZ'``: the letter order is reversed. End Sites are dropped.
"""
import numpy as np
from numpy.typing import ArrayLike

from . import quaternions as quat
from .motion import Motion, check_finite, check_sampling
from .errors import DeftNetError


class BVHError(DeftNetError, ValueError):
    """A BVH file that cannot be parsed."""


def _parse_hierarchy(tokens):
    names, parents, offsets, channels = [], [], [], []
    stack, last = [], None
    if tokens[:1] != ["HIERARCHY"]:
        raise BVHError("file does not start with HIERARCHY")
    i = 1
    while i < len(tokens):
        t = tokens[i]
        if t in ("ROOT", "JOINT"):
            names.append(tokens[i + 1])
            parents.append(stack[-1] if stack else -1)
            offsets.append([0.0, 0.0, 0.0])
            channels.append([])
            last = len(names) - 1
            i += 2
        elif t == "End":
            last = None                       # End Site: parse and drop
            i += 2
        elif t == "{":
            stack.append(last if last is not None else -2)
            i += 1
        elif t == "}":
            stack.pop()
            i += 1
        elif t == "OFFSET":
            if last is not None and stack and stack[-1] == last:
                offsets[last] = [float(v) for v in tokens[i + 1:i + 4]]
            i += 4
        elif t == "CHANNELS":
            n = int(tokens[i + 1])
            channels[last] = tokens[i + 2:i + 2 + n]
            i += 2 + n
        elif t == "MOTION":
            return names, parents, np.array(offsets, dtype=np.float64), channels, i + 1
        else:
            raise BVHError(f"unexpected token {t!r} in HIERARCHY")
    raise BVHError("no MOTION section")


def _head_and_frames(fh, frames):
    """The text of an open BVH file up to its first ``frames`` motion lines."""
    lines, after = [], None
    for line in fh:
        lines.append(line)
        if after is None and line.strip().upper().startswith("MOTION"):
            after = 0
        elif after is not None:
            after += 1
            if after >= 2 + frames:               # "Frames:", "Frame Time:", the frames
                break
    return "".join(lines)


def read_bvh(path: str, max_frames: int | None = None) -> Motion:
    """Read a BVH file into a Motion (fps from ``Frame Time``, file units and axes);
    ``max_frames``: only the first frames (e.g. 1 to look at the skeleton in a pose)."""
    with open(path, "r", encoding="utf-8", errors="replace") as fh:
        text = fh.read() if max_frames is None else _head_and_frames(fh, int(max_frames))
    head, sep, _ = text.partition("MOTION")
    if not sep:
        raise BVHError(f"{path}: no MOTION section")
    tokens = (head + "MOTION").split()
    try:
        names, parents, offsets, channels, _ = _parse_hierarchy(tokens)
    except (IndexError, ValueError) as exc:
        raise BVHError(f"{path}: {exc}") from None
    lines = text[len(head) + len("MOTION"):].strip().splitlines()
    frames = frame_time = None
    body_start = 0
    for k, line in enumerate(lines[:4]):
        low = line.strip().lower()
        if low.startswith("frames:"):
            frames = int(line.split(":")[1])
        elif low.startswith("frame time:"):
            frame_time = float(line.split(":")[1])
            body_start = k + 1
            break
    if frames is None or frame_time is None or frame_time <= 0:
        raise BVHError(f"{path}: missing Frames / Frame Time")
    fps = 1.0 / frame_time
    if abs(fps - round(fps)) < 0.01:          # 0.016667 s -> 60 fps, 0.033333 s -> 30 fps
        fps = float(round(fps))
    check_sampling(fps, frames, path)
    n_chan = sum(len(c) for c in channels)
    if max_frames is not None:
        frames = min(frames, int(max_frames))
    data = np.array(" ".join(lines[body_start:body_start + frames]).split(), dtype=np.float64)
    if data.size != frames * n_chan:
        raise BVHError(f"{path}: expected {frames}x{n_chan} values, found {data.size}")
    data = data.reshape(frames, n_chan)
    joint_of_column = np.repeat(np.arange(len(channels)), [len(c) for c in channels])
    per_joint = np.zeros((frames, len(names), 1))
    np.add.at(per_joint[:, :, 0], (slice(None), joint_of_column), data)
    check_finite({"channel": per_joint}, names, np.arange(frames), path)
    return _to_motion(names, parents, offsets, channels, data, fps)


def _channel_columns(chans, start):
    """Data columns of one joint's channels starting at column ``start``: positions in
    X, Y, Z order (None where absent), rotations as listed, and the rotations' axis letters."""
    pos, rot, letters = [None] * 3, [], ""
    for k, c in enumerate(chans):
        axis = "XYZ".index(c[0].upper())
        if c.lower().endswith("position"):
            pos[axis] = start + k
        elif c.lower().endswith("rotation"):
            rot.append(start + k)
            letters += c[0].upper()
    return pos, rot, letters


def _to_motion(names, parents, offsets, channels, data, fps):
    f, b = data.shape[0], len(names)
    heads = np.zeros((b, 3))
    for j, p in enumerate(parents):
        heads[j] = offsets[j] + (heads[p] if p >= 0 else 0.0)
    rest = np.tile(np.eye(4), (b, 1, 1))
    rest[:, :3, 3] = heads
    rot = np.zeros((f, b, 4))
    rot[..., 0] = 1.0
    loc = np.zeros((f, b, 3))
    col = 0
    by_order = {}
    for j, chans in enumerate(channels):
        pos_cols, rot_cols, letters = _channel_columns(chans, col)
        col += len(chans)
        for axis, c in enumerate(pos_cols):
            if c is not None:
                # root: added to OFFSET; non-root: replaces OFFSET (basis = value - OFFSET)
                loc[:, j, axis] = data[:, c] - (0.0 if parents[j] < 0 else offsets[j, axis])
        if len(rot_cols) == 3:
            by_order.setdefault(letters[::-1], []).append((j, rot_cols))
        elif rot_cols:
            raise BVHError(f"joint {names[j]} has {len(rot_cols)} rotation channels")
    for order, items in by_order.items():
        joints = [j for j, _ in items]
        cols = np.array([c for _, c in items])                  # (J, 3) in listed order
        listed = np.radians(data[:, cols])                      # (F, J, 3)
        angles = np.zeros_like(listed)
        for k, letter in enumerate(order[::-1]):
            angles[..., "XYZ".index(letter)] = listed[..., k]
        rot[:, joints] = quat.from_euler(angles, order)
    return Motion(fps=float(fps), bone_names=list(names), parents=np.array(parents),
                  rest=rest, lengths=np.zeros(b), rotations=quat.make_continuous(rot),
                  locations=loc, scales=np.ones((f, b, 3)))


def transform_bvh(text: str, linear: ArrayLike,
                  translation: ArrayLike = (0.0, 0.0, 0.0)) -> str:
    """The BVH ``text`` expressed in another space, channel layout and names kept.

    linear: 3x3 rotation times a uniform scale; every OFFSET and position channel is
    multiplied by it, the root's positions are also moved by ``translation``, and every
    rotation is conjugated by its rotation part (so each joint keeps its motion).
    """
    linear = np.asarray(linear, dtype=np.float64)
    scale = float(np.cbrt(abs(np.linalg.det(linear))))
    turn = quat.from_matrix(linear / scale)
    head, sep, body = text.partition("MOTION")
    if not sep:
        raise BVHError("no MOTION section")
    names, parents, _, channels, _ = _parse_hierarchy((head + "MOTION").split())
    out = []
    for line in head.splitlines():
        if line.strip().startswith("OFFSET"):
            v = linear @ np.array(line.split()[1:4], dtype=np.float64)
            line = f"{line[:len(line) - len(line.lstrip())]}OFFSET {v[0]:.6f} {v[1]:.6f} {v[2]:.6f}"
        out.append(line)
    lines = body.strip().splitlines()
    data = np.array(" ".join(lines[2:]).split(), dtype=np.float64).reshape(len(lines) - 2, -1)
    col = 0
    for j, chans in enumerate(channels):
        pos, rot, letters = _channel_columns(chans, col)
        col += len(chans)
        if any(c is not None for c in pos):
            if None in pos:
                raise BVHError(f"joint {names[j]} has only some position channels")
            data[:, pos] = data[:, pos] @ linear.T + (np.asarray(translation) if parents[j] < 0
                                                      else 0.0)
        if len(rot) == 3:
            order = letters[::-1]                         # Blender's order: applied first first
            angles = np.zeros((len(data), 3))
            angles[:, ["XYZ".index(a) for a in letters]] = np.radians(data[:, rot])
            q = quat.multiply(quat.multiply(turn, quat.from_euler(angles, order)),
                              quat.conjugate(turn))
            data[:, rot] = np.degrees(quat.to_euler(q, order)[:, ["XYZ".index(a) for a in letters]])
    rows = "\n".join(" ".join(f"{v:.6f}" for v in row) for row in data)
    return "\n".join(out) + "\nMOTION\n" + "\n".join(lines[:2]) + "\n" + rows + "\n"
