"""What a glTF/GLB file says about its animation timing, read without Blender.

glTF stores key times in seconds and no frame rate; Blender's importer places keys at
``time * scene fps``. Exported animation is sampled uniformly, so the rate at which the keys
were written is the file's frame rate: importing at that rate puts every key on a frame.
"""
import json
import struct
from typing import Any

from .errors import DeftNetError

GLB_MAGIC = b"glTF"
_JSON_CHUNK = 0x4E4F534A


class GLTFError(DeftNetError, ValueError):
    """A file that is not readable as glTF."""


def read_json(path: str) -> dict[str, Any]:
    """The JSON document of a .gltf or .glb file."""
    with open(path, "rb") as fh:
        data = fh.read()
    try:
        if data[:4] == GLB_MAGIC:
            length, kind = struct.unpack("<II", data[12:20])
            if kind != _JSON_CHUNK:
                raise GLTFError(f"{path}: the GLB's first chunk is not JSON")
            return json.loads(data[20:20 + length])
        return json.loads(data)
    except (struct.error, UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise GLTFError(f"{path}: not a glTF file ({exc})") from None


def key_rate(document: dict[str, Any]) -> float | None:
    """Frames per second of the densest uniformly sampled animation channel (rounded to a
    whole rate when within 1 %), or None when the file has no sampled animation."""
    accessors = document.get("accessors", [])
    rates = []
    for animation in document.get("animations", []):
        for sampler in animation.get("samplers", []):
            try:
                acc = accessors[sampler["input"]]
                count, t0, t1 = int(acc["count"]), float(acc["min"][0]), float(acc["max"][0])
            except (KeyError, IndexError, TypeError, ValueError):
                continue
            if count >= 2 and t1 > t0:
                rates.append((count - 1) / (t1 - t0))
    if not rates:
        return None
    rate = max(rates)
    return float(round(rate)) if abs(rate - round(rate)) <= 0.01 * rate else rate
