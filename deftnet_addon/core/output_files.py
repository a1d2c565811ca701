"""Outputs that are complete or absent: temporary names beside the final path, PNG checks.

A writer puts its bytes under :func:`temporary_path` (same folder, so the final
:func:`commit` is an atomic rename), checks them, and only then renames. A run that was
killed leaves a hidden temporary behind; :func:`remove_stale` deletes those of one output
before it is written again. Blender's own ``NAME@`` save temporaries are covered too.
"""
import glob
import os
import struct
import zlib

from .errors import DeftNetError

TEMP_TAG = ".deftnet-partial-"
PNG_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_PNG_CHANNELS = {0: 1, 2: 3, 3: 1, 4: 2, 6: 4}


class OutputError(DeftNetError, OSError):
    """An output that could not be written completely (full disk, permissions, a bad path)."""


def temporary_path(final: str) -> str:
    """A hidden name beside ``final`` for this process, keeping its extension."""
    folder, name = os.path.split(os.path.abspath(final))
    stem, ext = os.path.splitext(name)
    return os.path.join(folder, f".{stem}{TEMP_TAG}{os.getpid()}{ext}")


def remove_stale(final: str) -> list[str]:
    """Delete temporaries of ``final`` left by killed runs (ours and Blender's ``@`` files)."""
    folder, name = os.path.split(os.path.abspath(final))
    stem, ext = os.path.splitext(name)
    pattern = os.path.join(glob.escape(folder),
                           f".{glob.escape(stem)}{TEMP_TAG}*{glob.escape(ext)}")
    stale = glob.glob(pattern) + glob.glob(pattern + "@")
    stale += [p for p in [os.path.join(folder, name + "@")] if os.path.isfile(p)]
    for path in stale:
        try:
            os.remove(path)
        except OSError:
            pass
    return stale


def short_reason(exc: BaseException) -> str:
    """The last line of an error's message (Blender's operator errors end with the reason)."""
    lines = [ln.strip() for ln in str(exc).splitlines() if ln.strip()]
    return lines[-1].removeprefix("Error: ") if lines else type(exc).__name__


def discard(path: str) -> None:
    """Remove a temporary (no error when it is already gone)."""
    try:
        os.remove(path)
    except FileNotFoundError:
        pass


def commit(temporary: str, final: str) -> None:
    """Atomically move a checked temporary onto ``final``."""
    try:
        os.replace(temporary, final)
    except OSError as exc:
        discard(temporary)
        raise OutputError(f"cannot write {final}: {exc.strerror or exc}") from None


def write_text(path: str, text: str) -> None:
    """Write ``text`` to ``path`` atomically as UTF-8 (see :func:`write_bytes`)."""
    write_bytes(path, text.encode("utf-8"))


def write_bytes(path: str, data: bytes) -> None:
    """Write ``data`` to ``path`` atomically: a temporary beside it, read back, renamed."""
    remove_stale(path)
    temporary = temporary_path(path)
    try:
        with open(temporary, "wb") as fh:
            fh.write(data)
        with open(temporary, "rb") as fh:
            complete = fh.read() == data
    except OSError as exc:
        discard(temporary)
        raise OutputError(f"cannot write {path}: {exc.strerror or exc}") from None
    if not complete:
        discard(temporary)
        raise OutputError(f"{path} did not write completely")
    commit(temporary, path)


def check_png(path: str, size: tuple[int, int] | None = None) -> tuple[int, int]:
    """``(width, height)`` of a complete, uncorrupted PNG at ``path``, else OutputError.

    Every chunk's CRC is checked, the image data must inflate to exactly its rows, and the
    file must end with IEND; ``size`` (width, height), when given, must match.
    """
    try:
        with open(path, "rb") as fh:
            data = fh.read()
    except OSError as exc:
        raise OutputError(f"cannot read back {path}: {exc.strerror or exc}") from None
    bad = lambda why: OutputError(f"{path} is not a complete PNG ({why})")
    if not data.startswith(PNG_SIGNATURE):
        raise bad("no PNG signature")
    pos, header, idat, ended = len(PNG_SIGNATURE), None, [], False
    while pos + 12 <= len(data) and not ended:
        length, kind = struct.unpack(">I4s", data[pos:pos + 8])
        body = data[pos + 8:pos + 8 + length]
        crc = data[pos + 8 + length:pos + 12 + length]
        if len(body) != length or len(crc) != 4 or \
                zlib.crc32(kind + body) != struct.unpack(">I", crc)[0]:
            raise bad(f"chunk {kind!r} truncated or corrupt")
        if kind == b"IHDR":
            header = struct.unpack(">IIBB", body[:10])
        elif kind == b"IDAT":
            idat.append(body)
        ended = kind == b"IEND"
        pos += 12 + length
    if header is None or not ended:
        raise bad("missing IHDR or IEND")
    width, height, depth, colour = header
    row = 1 + (width * _PNG_CHANNELS.get(colour, 4) * depth + 7) // 8
    try:
        pixels = zlib.decompress(b"".join(idat))
    except zlib.error:
        raise bad("image data does not inflate") from None
    if len(pixels) != row * height:
        raise bad("image data has the wrong size")
    if size is not None and (width, height) != tuple(size):
        raise bad(f"{width}x{height}, expected {size[0]}x{size[1]}")
    return width, height
