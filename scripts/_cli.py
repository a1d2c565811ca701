"""Command-line conventions shared by the scripts: every error is one line on stderr.

Usage mistakes exit 2 (:class:`Parser`, :func:`usage_error`); a user error met while working
(any ``DeftNetError`` of the package, a bad input file) exits 1 with its message
(:func:`fail`). Tracebacks are for bugs only.
"""
import argparse
import os
import sys

import _bpy_env


def one_line(err) -> str:
    """The message of ``err`` (or a string) folded onto one line."""
    text = " ".join(str(err).split())
    return text or type(err).__name__


class Parser(argparse.ArgumentParser):
    """argparse that reports a usage mistake in one line and exits 2."""

    def error(self, message):
        self.exit(2, f"{self.prog}: error: {one_line(message)} (see --help)\n")


def usage_error(prog: str, message) -> int:
    """Print a usage mistake found after parsing; the exit status to return (2)."""
    print(f"{prog}: error: {one_line(message)}", file=sys.stderr, flush=True)
    return 2


def fail(prog: str, err) -> int:
    """Print a user error; the exit status to return (1)."""
    print(f"{prog}: error: {one_line(err)}", file=sys.stderr, flush=True)
    return 1


def stopped(exc: SystemExit) -> int:
    """The exit status of a ``SystemExit`` raised inside a script's ``main`` (argparse's
    usage status, or a one-line stop whose text is printed here: status 1)."""
    if isinstance(exc.code, str):
        print(exc.code, file=sys.stderr, flush=True)
    return exc.code if isinstance(exc.code, int) else 1


def leave(code: int) -> None:
    """Exit with ``code``. Under the bpy wheel (bpy imported into plain Python) the process
    leaves without interpreter teardown: the 4.2 wheel crashes at exit once an add-on (the
    FBX or glTF importer) has registered operators, which would turn a success into a
    segfault. Everything is written and flushed before that, and the temporary folders
    :mod:`_bpy_env` made are removed."""
    sys.stdout.flush()
    sys.stderr.flush()
    if "bpy" in sys.modules and not _bpy_env.inside_blender():
        _bpy_env.discard_temporary()
        os._exit(code)
    sys.exit(code)


def same_file(a: str, b: str) -> bool:
    """True when paths ``a`` and ``b`` name the same file (existing or not)."""
    try:
        return os.path.samefile(a, b)
    except OSError:
        return os.path.normcase(os.path.abspath(a)) == os.path.normcase(os.path.abspath(b))


def finite_float(text: str) -> float:
    """argparse type: a finite number."""
    try:
        value = float(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a number, got {text!r}") from None
    if value != value or value in (float("inf"), float("-inf")):
        raise argparse.ArgumentTypeError(f"expected a finite number, got {text!r}")
    return value


def positive_int(text: str) -> int:
    """argparse type: an integer >= 1."""
    try:
        value = int(text)
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected a whole number, got {text!r}") from None
    if value < 1:
        raise argparse.ArgumentTypeError(f"expected a whole number of at least 1, got {value}")
    return value
