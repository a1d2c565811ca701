"""Rig mappings saved as JSON presets, and the presets shipped for common rig families.

A preset file is ``{"format": "deftnet-rig-mapping", "version": 1, "name": ..., "joints":
{canonical joint: bone name}}`` (a bare ``{joint: bone}`` object is read too). Bones are
matched to a rig exactly, else ignoring case and namespace prefixes (``mixamorig1:``,
``Armature|``), so one preset serves every export of a family.
"""
import json
import os
from collections.abc import Iterable
from typing import Any

from .output_files import write_text
from .skeleton import CANONICAL_JOINTS, MappingError, normalise_name

FORMAT = "deftnet-rig-mapping"
SHIPPED_DIR = os.path.join(os.path.dirname(os.path.dirname(os.path.abspath(__file__))), "presets")


def _check_joints(joints, where):
    if not isinstance(joints, dict) or not all(isinstance(v, str) for v in joints.values()):
        raise MappingError(f"{where}: expected {{joint: bone name}} for the canonical joints")
    unknown = sorted(set(joints) - set(CANONICAL_JOINTS))
    missing = [j for j in CANONICAL_JOINTS if not joints.get(j)]
    if unknown:
        raise MappingError(f"{where}: unknown joint(s) {', '.join(unknown)}")
    if missing:
        raise MappingError(f"{where}: no bone for {', '.join(missing)}")


def preset_dict(mapping: dict[str, str], name: str = "") -> dict[str, Any]:
    """The JSON object of a preset holding ``mapping`` ({joint: bone})."""
    _check_joints(mapping, "mapping")
    return {"format": FORMAT, "version": 1, "name": name,
            "joints": {j: mapping[j] for j in CANONICAL_JOINTS}}


def save_preset(path: str, mapping: dict[str, str], name: str = "") -> None:
    """Write ``mapping`` as a preset file, atomically (MappingError when a joint has no bone,
    OutputError when the file cannot be written)."""
    write_text(path, json.dumps(preset_dict(mapping, name), indent=2) + "\n")


def load_preset(path: str) -> tuple[str, dict[str, str]]:
    """``(name, {joint: bone})`` of a preset file; MappingError for a missing or bad file."""
    try:
        with open(path, "r", encoding="utf-8") as fh:
            data = json.load(fh)
    except OSError as exc:
        raise MappingError(f"cannot read mapping file {path}: {exc.strerror}") from None
    except ValueError as exc:
        raise MappingError(f"mapping file {path} is not valid JSON: {exc}") from None
    if isinstance(data, dict) and "joints" in data:
        name, joints = str(data.get("name") or ""), data["joints"]
    else:
        name, joints = "", data
    _check_joints(joints, f"mapping file {os.path.basename(path)}")
    return name or os.path.splitext(os.path.basename(path))[0], dict(joints)


def fit_preset(mapping: dict[str, str], bone_names: Iterable[str]) -> dict[str, str]:
    """``mapping`` with each bone resolved to a bone of the rig (exact, else ignoring case and
    namespace); MappingError naming the joints whose bone the rig lacks."""
    names = list(bone_names)
    loose = {}
    for n in names:
        loose.setdefault(normalise_name(n), n)
    out, missing = {}, []
    for joint in CANONICAL_JOINTS:
        bone = mapping.get(joint, "")
        hit = bone if bone in names else loose.get(normalise_name(bone))
        if hit is None:
            missing.append(f"{joint} ({bone!r})")
        else:
            out[joint] = hit
    if missing:
        raise MappingError("mapping names bones this rig does not have: " + ", ".join(missing))
    return out


def shipped_presets() -> dict[str, str]:
    """{preset id: file path} of the presets shipped with the add-on, sorted by id."""
    files = sorted(f for f in os.listdir(SHIPPED_DIR) if f.endswith(".json"))
    return {os.path.splitext(f)[0]: os.path.join(SHIPPED_DIR, f) for f in files}
