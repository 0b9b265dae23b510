"""The exceptions flexarm raises.

Two kinds only, so that callers can catch them without knowing the internals:

* :class:`ConfigError` (a ``ValueError``): an input, a parameter or a config
  file is wrong. The message is one line naming the field, the value received
  and what is allowed.
* :class:`SimulationError` (a ``RuntimeError``): a computation that was set up
  correctly could not be carried out (for example a simulation diverged).

One warning: :class:`PerformanceWarning`, for a computation that gives the
right results but is set up to run slower than it could.
"""

from __future__ import annotations

import difflib
from collections.abc import Iterable

__all__ = ["ConfigError", "PerformanceWarning", "SimulationError", "shown", "unknown_choice"]

#: the longest message a ConfigError carries, characters (a longer one is cut in the middle)
MAX_MESSAGE = 1000


class ConfigError(ValueError):
    """A parameter, option or configuration value is invalid.

    The message is kept to one line: line breaks in it (from a key or a file
    name that holds one) are written as ``\\n``, and a message longer than
    :data:`MAX_MESSAGE` characters is cut in the middle.
    """

    def __init__(self, message: object = "") -> None:
        text = str(message).replace("\r", "\\r").replace("\n", "\\n")
        if len(text) > MAX_MESSAGE:
            half = MAX_MESSAGE // 2 - 3
            text = text[:half] + " ... " + text[-half:]
        super().__init__(text)


class SimulationError(RuntimeError):
    """A simulation or computation failed at run time."""


class PerformanceWarning(UserWarning):
    """Right results, but set up to run slower than it could (the message says how to fix it)."""


def shown(value: object, limit: int = 60) -> str:
    """``repr(value)``, cut to about ``limit`` characters for an error message."""
    try:
        r = repr(value)
    except ValueError:  # an int too long for its decimal string (sys.set_int_max_str_digits)
        r = f"<an integer of {value.bit_length()} bits>" if isinstance(value, int) else type(value).__name__
    return r if len(r) <= limit else r[:limit] + " ..."


def unknown_choice(what: str, value: object, valid: Iterable[str]) -> ConfigError:
    """Build the error for an unknown name, listing the valid ones.

    The nearest valid name, if any is close, is suggested first.
    """
    valid = sorted(valid)
    close = difflib.get_close_matches(str(value)[:100], valid, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ConfigError(f"unknown {what} {shown(value)}{hint}; valid: {', '.join(valid)}")
