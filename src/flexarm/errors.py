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

__all__ = ["ConfigError", "PerformanceWarning", "SimulationError", "unknown_choice"]


class ConfigError(ValueError):
    """A parameter, option or configuration value is invalid."""


class SimulationError(RuntimeError):
    """A simulation or computation failed at run time."""


class PerformanceWarning(UserWarning):
    """Right results, but set up to run slower than it could (the message says how to fix it)."""


def unknown_choice(what: str, value: object, valid: Iterable[str]) -> ConfigError:
    """Build the error for an unknown name, listing the valid ones.

    The nearest valid name, if any is close, is suggested first.
    """
    valid = sorted(valid)
    close = difflib.get_close_matches(str(value), valid, n=1)
    hint = f" (did you mean {close[0]!r}?)" if close else ""
    return ConfigError(f"unknown {what} {value!r}{hint}; valid: {', '.join(valid)}")
