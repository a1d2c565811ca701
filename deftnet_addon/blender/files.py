"""Saving verified copies of the current .blend file."""
from collections.abc import Iterable

import bpy

from ..core import output_files
from ..core.output_files import OutputError


def save_blend_copy(path: str, actions: Iterable[str] = ()) -> None:
    """Save a compressed copy of the current file at ``path``, atomically and verified.

    The copy is written under a temporary name in the same folder, read back (it must
    parse and hold every action named in ``actions``) and only then renamed onto ``path``:
    a full disk or an interrupted save never leaves a broken file under the final name.
    """
    output_files.remove_stale(path)
    temporary = output_files.temporary_path(path)
    try:
        bpy.ops.wm.save_as_mainfile(filepath=temporary, copy=True, compress=True,
                                    check_existing=False)
    except RuntimeError as exc:
        output_files.remove_stale(path)
        raise OutputError(f"saving {path} failed ({output_files.short_reason(exc)})") from None
    try:
        missing = _missing_actions(temporary, actions)
    except (RuntimeError, OSError):
        missing = None
    if missing is None or missing:
        output_files.discard(temporary)
        why = ("the written file does not read back: is the disk full?" if missing is None
               else f"the written file lacks {', '.join(missing)}")
        raise OutputError(f"saving {path} failed ({why})")
    output_files.commit(temporary, path)


def _missing_actions(path, actions):
    with bpy.data.libraries.load(path) as (source, _target):
        present = set(source.actions)
    return [name for name in actions if name not in present]
