"""scripts/dev/fetch_bvhtools_mocap.py: byte-identical captures, frame-exact walking stretches,
and a refusal (one line, nothing written) for an archive that is not the expected one."""
import glob
import io
import os
import subprocess
import sys
import tarfile

import numpy as np
import pytest

from helpers import MOCAP, ROOT, load_script, repository

fetch = load_script("dev/fetch_bvhtools_mocap")
bvh = repository("core.bvh")
SCRIPT = os.path.join(ROOT, "scripts", "dev", "fetch_bvhtools_mocap.py")
WALKS = sorted(glob.glob(os.path.join(MOCAP, "cmu_cc", "007_0[1-3].bvh")))
pytestmark = pytest.mark.skipif(not WALKS, reason=f"no shared CMU walks found at {MOCAP}")


def _sdist(tmp_path, members):
    """A .tar.gz holding ``members`` {name: bytes}; (path, its SHA-256)."""
    buf = io.BytesIO()
    with tarfile.open(fileobj=buf, mode="w:gz") as tar:
        for name, data in members.items():
            info = tarfile.TarInfo(name)
            info.size = len(data)
            tar.addfile(info, io.BytesIO(data))
    path = tmp_path / "bvhtools-1.6.0.tar.gz"
    path.write_bytes(buf.getvalue())
    return str(path), fetch.sha256(buf.getvalue())


def test_captures_copied_byte_identical_and_walking_cut_frame_exact(tmp_path, monkeypatch):
    walk = open(WALKS[0], "rb").read().replace(b"\n", b"\r\n")      # CRLF, as the package's are
    member = "bvhtools-1.6.0/testBvhFiles/test.bvh"
    sdist, digest = _sdist(tmp_path, {member: walk})
    monkeypatch.setattr(fetch, "SDIST_SHA256", digest)
    monkeypatch.setattr(fetch, "CAPTURES", {member: ("bvhtools_1.bvh", fetch.sha256(walk))})
    monkeypatch.setattr(fetch, "UNIT_TO_MM", 10.0)
    monkeypatch.setattr(fetch, "WALK_SECONDS", 2.0)
    out = tmp_path / "out"
    fetch.main(["--out", str(out), "--sdist", sdist])
    copy = out / "bvhtools" / "bvhtools_1.bvh"
    assert copy.read_bytes() == walk
    assert fetch.sha256(walk) in (out / "bvhtools" / "SOURCES.md").read_text()
    source = bvh.read_bvh(str(copy))
    cuts = sorted((out / "bvhtools_walking").glob("bvhtools_walk_1_*.bvh"))
    stretches = fetch.walking_stretches(str(copy))
    assert cuts and len(cuts) == len(stretches)
    for path, (first, end) in zip(cuts, stretches):
        assert path.name == f"bvhtools_walk_1_{first:05d}.bvh"
        part = bvh.read_bvh(str(path))
        assert part.fps == pytest.approx(source.fps)
        assert part.bone_names == source.bone_names
        assert end - first >= fetch.WALK_SECONDS * source.fps
        np.testing.assert_array_equal(part.locations, source.locations[first:end])
        np.testing.assert_array_equal(part.rotations, source.rotations[first:end])


def test_standing_still_is_no_walking(tmp_path):
    text = open(WALKS[0]).read()
    head, _, rest = text.partition("MOTION")
    lines = rest.strip("\n").split("\n")
    still = f"{head}MOTION\nFrames: 300\n{lines[1]}\n" + "\n".join([lines[2]] * 300) + "\n"
    path = tmp_path / "still.bvh"
    path.write_text(still)
    assert fetch.walking_stretches(str(path)) == []


def test_wrong_archive_refused_in_one_line_and_nothing_written(tmp_path):
    sdist, _ = _sdist(tmp_path, {"bvhtools-1.6.0/testBvhFiles/test.bvh": b"HIERARCHY\n"})
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, SCRIPT, "--out", str(out), "--sdist", sdist],
                         capture_output=True, text=True)
    assert run.returncode != 0
    assert run.stderr.strip().count("\n") == 0 and "SHA-256" in run.stderr
    assert not out.exists()
