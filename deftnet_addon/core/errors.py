"""The one user-error type of DeFT-Net.

Every mistake a user can make (a bad file, a rig that cannot be mapped, contacts that do not
form a cycle, a period out of range) raises a subclass of :class:`DeftNetError`. Operators,
handlers and scripts catch this one type and report its message in one line; anything else is a
bug and keeps its traceback.
"""


class DeftNetError(Exception):
    """A user-facing error: its message is one line that says what to change."""


def sentence(message: str) -> str:
    """``message`` (an error's lower-case text) as a report: its first letter capitalised."""
    return message[:1].upper() + message[1:]
