"""The measurement vector's layout: which channel sits where (docs/design.md, section 3).

The rig measures, per link i = 1..N, the hub angle theta_i (encoder, rad),
the strain gauges' deflection angle alpha_i (rad) and the filtered rates of
both (rad/s). The simulator writes them into one vector y (4N,) per sample
and every controller, observer and analysis reads them from it; this module
is the one place that says in which order. Everything else asks a
:class:`MeasurementLayout` for names and indices instead of writing
``y[4 * i + 2]`` or ``y[0::4]``.

Adding a sensor channel: add its name to :data:`CHANNELS` (say, ``"tip_accel"``
after ``"alpha_dot"``) and write its value in the sensor model
(:func:`flexarm._simkernel.measure`, which receives its index row from
:meth:`MeasurementLayout.index_table`). The controllers' column counts, the
observers' inputs, the labels of a result and the analyses follow from the
layout.

>>> lay = MeasurementLayout(2)
>>> lay.names
('theta1', 'alpha1', 'theta1_dot', 'alpha1_dot', 'theta2', 'alpha2', 'theta2_dot', 'alpha2_dot')
>>> lay.hub_angle.tolist(), lay.index("alpha_dot", 2)
([0, 4], 7)
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from .errors import ConfigError, unknown_choice

__all__ = ["CHANNELS", "MeasurementLayout"]

IntArray = NDArray[np.int64]

#: The channels measured on every link, in their order within the link's block, with their units.
CHANNELS: dict[str, str] = {
    "theta": "rad, hub angle (quantised encoder)",
    "alpha": "rad, gauge deflection angle (noisy strain gauges)",
    "theta_dot": "rad/s, filtered rate of theta",
    "alpha_dot": "rad/s, filtered rate of alpha",
}


@dataclass(frozen=True)
class MeasurementLayout:
    """Names and indices of the measurement vector of an arm of ``n_links`` links.

    The vector is ordered link by link; within a link's block the channels
    follow :data:`CHANNELS`. Channel names carry the link number from 1:
    ``theta1, alpha1, theta1_dot, alpha1_dot, theta2, ...``.
    """

    n_links: int

    def __post_init__(self) -> None:
        N = self.n_links
        if isinstance(N, bool) or not isinstance(N, (int, np.integer)) or N < 1:
            raise ConfigError(f"MeasurementLayout.n_links = {N!r}: must be an integer >= 1")

    @property
    def per_link(self) -> int:
        """Channels per link (4 today)."""
        return len(CHANNELS)

    @property
    def size(self) -> int:
        """Length of the measurement vector."""
        return self.per_link * self.n_links

    @property
    def names(self) -> tuple[str, ...]:
        """Every channel's name, in vector order."""
        out = []
        for i in range(1, self.n_links + 1):
            for ch in CHANNELS:
                base, _, suffix = ch.partition("_")
                out.append(f"{base}{i}_{suffix}" if suffix else f"{base}{i}")
        return tuple(out)

    def index(self, channel: str, link: int) -> int:
        """Position of ``channel`` (a key of :data:`CHANNELS`) of ``link`` (1..N) in the vector."""
        if channel not in CHANNELS:
            raise unknown_choice("measurement channel", channel, CHANNELS)
        if not 1 <= link <= self.n_links:
            raise ConfigError(f"link = {link!r}: must be 1..{self.n_links}")
        return (link - 1) * self.per_link + list(CHANNELS).index(channel)

    def indices(self, channel: str) -> IntArray:
        """Positions of ``channel`` for links 1..N, (N,)."""
        return np.array([self.index(channel, i) for i in range(1, self.n_links + 1)], dtype=np.int64)

    def index_table(self) -> IntArray:
        """(channels, N) positions: row c holds channel c of :data:`CHANNELS` for every link.

        The compiled sensor model and loop take this array instead of hard-coded offsets.
        """
        return np.array([self.indices(ch) for ch in CHANNELS], dtype=np.int64)

    @property
    def hub_angle(self) -> IntArray:
        """Positions of theta_i (rad), (N,)."""
        return self.indices("theta")

    @property
    def deflection(self) -> IntArray:
        """Positions of alpha_i (rad), (N,)."""
        return self.indices("alpha")

    @property
    def hub_rate(self) -> IntArray:
        """Positions of theta_i' (rad/s), (N,)."""
        return self.indices("theta_dot")

    @property
    def deflection_rate(self) -> IntArray:
        """Positions of alpha_i' (rad/s), (N,)."""
        return self.indices("alpha_dot")

    def block(self, link: int) -> slice:
        """The slice of ``link``'s (1..N) channels."""
        self.index("theta", link)
        start = (link - 1) * self.per_link
        return slice(start, start + self.per_link)
