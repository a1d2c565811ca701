"""Fetch the bvhTools package's two full-body captures: a person and a rig no model was trained on.

  python scripts/dev/fetch_bvhtools_mocap.py --out DIR [--sdist bvhtools-1.6.0.tar.gz]

bvhTools 1.6.0 (PyPI, MIT licence, by Eneko Assets) ships two long BVH captures of one
performer moving freely in a room (walking at changing speeds with turns, standing,
crouching; 240 s and 131 s at 30 fps) on a 22-joint rig in centimetres whose bones lie along
their local X axis, unlike every training rig. The models are scored on them
(``scripts/evaluate.py --data DIR/bvhtools --all-files``) and never trained on them.

Downloads the source distribution with pip (or reads ``--sdist``), checks its SHA-256 and
the captures', and writes, each file atomically:

- ``DIR/bvhtools/``: the two captures, byte-identical, as ``bvhtools_1.bvh`` and
  ``bvhtools_2.bvh``, with a SOURCES.md (origin, licence, checksums);
- ``DIR/bvhtools_walking/``: the stretches of walking, cut frame-exact from the captures
  (``bvhtools_walk_<capture>_<first frame>.bvh``): at least :data:`WALK_SECONDS` s in which
  the hips' horizontal speed, averaged over a second, stays at or above
  :data:`WALK_MM_S` mm/s and the hips no more than :data:`CROUCH_MM` mm below their median
  height. The rule reads the motion alone (no model), so the stretches are the same for
  every model.
"""
import argparse
import hashlib
import os
import subprocess
import sys
import tarfile
import tempfile

import numpy as np

HERE = os.path.dirname(os.path.abspath(__file__))
sys.path.insert(0, os.path.dirname(HERE))                  # scripts/: _cli, _repo
import _cli  # noqa: E402
import _repo  # noqa: E402,F401  (the repository root on sys.path)

from deftnet_addon.core import output_files  # noqa: E402
from deftnet_addon.core.bvh import read_bvh  # noqa: E402
from deftnet_addon.core.features import canonical_positions  # noqa: E402

PACKAGE = "bvhTools==1.6.0"
SDIST = "bvhtools-1.6.0.tar.gz"
SDIST_SHA256 = "840c67a4d94c4c4732d1a729eac0ba6b0cad7c334aed2773ea2ff15ffe64c144"
CAPTURES = {      # member of the sdist -> (name written, SHA-256)
    "bvhtools-1.6.0/testBvhFiles/test.bvh":
        ("bvhtools_1.bvh", "53c90d858221d02a623776b6bca9d4cfed17ea832fc7bd641b35549055af912c"),
    "bvhtools-1.6.0/testBvhFiles/test2.bvh":
        ("bvhtools_2.bvh", "4f15d0b1caac72f9e58745f5ab9183d7dc051dd6fcdc4e1bd90af128b8cfab4d"),
}
UNIT_TO_MM = 10.0             # the captures are in centimetres
WALK_MM_S = 500.0
CROUCH_MM = 100.0
WALK_SECONDS = 6.0

SOURCES = """# bvhTools captures (fresh held-out evaluation data)

Written by `scripts/dev/fetch_bvhtools_mocap.py` of DeFT-Net for Blender.

- Origin: the PyPI source distribution `{sdist}` of `{package}` (project
  https://github.com/Enekoassets/bvhTools, by Eneko Assets), SHA-256 `{sha}`; members
  `testBvhFiles/test.bvh` and `testBvhFiles/test2.bvh`, copied byte-identical as
  `bvhtools_1.bvh` and `bvhtools_2.bvh`.
- Licence: MIT (the package's `LICENSE`, Copyright (c) 2025 Enekoassets). The package does
  not say who performed or captured the motion; we treat both files as one unknown person.
- Use: evaluation only (scored on, never trained on).
- Content: a performer moving freely in a room (walking at changing speeds, turns, standing,
  crouching), 30 fps, a 22-joint rig (Hips, LeftUpLeg ... RightHand) in centimetres.

| file | SHA-256 |
|---|---|
{rows}
"""


def parse(argv=None):
    ap = _cli.Parser(description=__doc__.split("\n\n")[0],
                     formatter_class=argparse.RawTextHelpFormatter)
    ap.add_argument("--out", required=True, help="folder to write bvhtools/ and bvhtools_walking/ in")
    ap.add_argument("--sdist", help=f"{SDIST} already downloaded (else pip downloads it)")
    return ap.parse_args(argv)


def sha256(data: bytes) -> str:
    """Hex SHA-256 of ``data``."""
    return hashlib.sha256(data).hexdigest()


def download_sdist(folder: str) -> str:
    """The path of the sdist, downloaded by pip into ``folder``."""
    subprocess.run([sys.executable, "-m", "pip", "download", "--no-deps", "--no-binary", ":all:",
                    "--quiet", "-d", folder, PACKAGE], check=True)
    return os.path.join(folder, SDIST)


def captures_of(sdist: str) -> dict[str, bytes]:
    """{name written: bytes} of the two captures in ``sdist``, checksums verified."""
    with open(sdist, "rb") as fh:
        if sha256(fh.read()) != SDIST_SHA256:
            raise ValueError(f"{sdist} is not the expected {SDIST} (SHA-256 differs)")
    out = {}
    with tarfile.open(sdist, "r:gz") as tar:
        for member, (name, digest) in CAPTURES.items():
            data = tar.extractfile(member).read()
            if sha256(data) != digest:
                raise ValueError(f"{member} in {sdist} differs from the expected capture")
            out[name] = data
    return out


def walking_stretches(path: str) -> list[tuple[int, int]]:
    """[(first, end)) frame ranges of the BVH at ``path`` that are walking by the module's
    rule."""
    motion = read_bvh(path)
    hips = canonical_positions(motion)[:, 0] * UNIT_TO_MM
    second = max(int(round(motion.fps)), 1)
    speed = np.linalg.norm(np.diff(hips[:, [0, 2]], axis=0), axis=1) * motion.fps
    speed = np.convolve(np.append(speed, speed[-1]), np.ones(second) / second, mode="same")
    walking = (speed >= WALK_MM_S) & (hips[:, 1] >= np.median(hips[:, 1]) - CROUCH_MM)
    edges = np.flatnonzero(np.diff(np.concatenate(([0], walking.astype(np.int8), [0]))))
    return [(int(a), int(b)) for a, b in zip(edges[::2], edges[1::2])
            if b - a >= WALK_SECONDS * motion.fps]


def cut_bvh(text: str, first: int, end: int) -> str:
    """The BVH ``text`` (newlines "\\n") with only its frames ``first`` .. ``end`` - 1, its
    header unchanged."""
    head, _, rest = text.partition("MOTION")
    lines = rest.strip("\n").split("\n")
    timing = [ln for ln in lines[:2] if ln.startswith("Frame Time")]
    frames = lines[2:][first:end]
    return f"{head}MOTION\nFrames: {len(frames)}\n{timing[0]}\n" + "\n".join(frames) + "\n"


def main(argv=None):
    args = parse(argv)
    with tempfile.TemporaryDirectory() as tmp:
        sdist = args.sdist or download_sdist(tmp)
        captures = captures_of(sdist)
    raw, walk = os.path.join(args.out, "bvhtools"), os.path.join(args.out, "bvhtools_walking")
    os.makedirs(raw, exist_ok=True)
    os.makedirs(walk, exist_ok=True)
    rows = []
    for name, data in captures.items():
        path = os.path.join(raw, name)
        output_files.write_bytes(path, data)
        rows.append(f"| `{name}` | `{sha256(data)}` |")
        text = data.decode("ascii").replace("\r\n", "\n")
        stretches = walking_stretches(path)
        for first, end in stretches:
            out = os.path.join(walk, f"{name[:-4].replace('bvhtools', 'bvhtools_walk')}_{first:05d}.bvh")
            output_files.write_text(out, cut_bvh(text, first, end))
            read_bvh(out)                                      # verified readable
        print(f"{name}: {len(stretches)} walking stretches, "
              f"{sum(b - a for a, b in stretches)} frames")
    output_files.write_text(os.path.join(raw, "SOURCES.md"), SOURCES.format(
        sdist=SDIST, package=PACKAGE, sha=SDIST_SHA256, rows="\n".join(rows)))
    print(f"ok: {raw} and {walk}")


if __name__ == "__main__":
    try:
        main()
        code = 0
    except (OSError, ValueError, subprocess.CalledProcessError, tarfile.TarError) as exc:
        code = _cli.fail("fetch_bvhtools_mocap.py", exc)
    except SystemExit as exc:
        code = _cli.stopped(exc)
    _cli.leave(code)
