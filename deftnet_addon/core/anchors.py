"""Foot-anchor CSV in the layout the DeFT-Net authors released.

Columns: file key (e.g. ``walking1_s5.txt``), ``Period``, two tag columns (mp4 names),
then the anchor frames (raw 50 Hz indices, the first being the start frame 0). A header row
is recognised by a non-numeric Period and skipped; empty cells are ignored.
"""
import csv
import math


def read_anchors(path: str) -> dict[str, tuple[int, list[int]]]:
    """{file key: (period, [frames])}, period floored to an int as the authors' loader does."""
    out = {}
    with open(path, "r", encoding="utf-8", newline="") as fh:
        for row in csv.reader(fh):
            if len(row) < 2 or not row[0].strip():
                continue
            try:
                period = float(row[1])
            except ValueError:
                continue                                       # header
            frames = [int(float(v)) for v in row[4:] if v.strip()]
            out[row[0].strip()] = (int(math.floor(period)), frames)
    return out


def anchor_key(subject: str | int, action: str, subact: int) -> str:
    """The CSV key of a file: ``{action}{subact}_s{n}.txt`` (e.g. walking1_s5.txt)."""
    return f"{action}{subact}_s{str(subject).lstrip('Ss')}.txt"
