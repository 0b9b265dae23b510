"""Measured records from a real rig: a CSV of time series plus a JSON sidecar of the same name.

The packaged record (:func:`load_record` with no path) is 20 s at 500 Hz of a
Quanser 2-DOF Serial Flexible Link under Quanser's decoupled LQR (source and
MIT license in ``flexarm/data/NOTICE.md``). Any file in the same format
loads: the CSV has the columns listed below (degrees and amperes, as
recorded); the sidecar gives the sample rate and the controller.

Columns (per joint i = 1, 2): ``time_s``; ``theta{i}1_ref_deg`` (hub
reference); ``theta{i}1_deg`` (hub angle, encoder); ``theta{i}2_deg`` (tip
deflection angle from the root strain gauge); ``im{i}_cmd_A`` (commanded
current); ``im{i}_A`` (measured current).
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from .control import LinearController, state_feedback
from .errors import ConfigError

__all__ = ["RigRecord", "load_record", "PACKAGED_RECORD"]

FloatArray = NDArray[np.float64]
PACKAGED_RECORD = "quanser-2dsfl-lqr-square-20s.csv"
_COLUMNS = (
    "time_s",
    "theta11_ref_deg",
    "theta11_deg",
    "theta12_deg",
    "theta21_ref_deg",
    "theta21_deg",
    "theta22_deg",
    "im1_cmd_A",
    "im1_A",
    "im2_cmd_A",
    "im2_A",
)


@dataclass(frozen=True)
class RigRecord:
    """One measured run, in SI units.

    Attributes
    ----------
    t : (K,) s
    reference, hub_angle, deflection_angle : (K, 2) rad
        Hub references, encoder hub angles, gauge deflection angles.
    current_command, current : (K, 2) A
    sample_rate : float, Hz
    meta : dict
        The sidecar.
    source : str
        Where the record came from.
    """

    t: FloatArray
    reference: FloatArray
    hub_angle: FloatArray
    deflection_angle: FloatArray
    current_command: FloatArray
    current: FloatArray
    sample_rate: float
    meta: dict[str, Any] = field(repr=False)
    source: str = ""

    @property
    def duration(self) -> float:
        """s, from the first to the last sample."""
        return float(self.t[-1] - self.t[0])

    def controller(self) -> LinearController:
        """The recorded state feedback (sidecar ``K1``, ``K2``) as a flexarm controller."""
        c = self.meta["controller"]
        return state_feedback([c["K1"], c["K2"]], name="rig-lqr")

    def window(self, start: float, stop: float) -> slice:
        """Sample slice for [start, stop) s, checked against the record's length."""
        if not 0 <= start < stop:
            raise ConfigError(f"window [{start}, {stop}) s: need 0 <= start < stop")
        if stop > self.duration + 0.5 / self.sample_rate:
            raise ConfigError(
                f"window [{start}, {stop}) s: the record {self.source} is only {self.duration:.3f} s long"
            )
        return slice(int(round(start * self.sample_rate)), int(round(stop * self.sample_rate)))


def load_record(path: str | Path | None = None) -> RigRecord:
    """Load a rig record (CSV + JSON sidecar of the same name); default: the packaged Quanser run.

    Raises
    ------
    ConfigError
        A missing file or column, or a sidecar that disagrees with the CSV.
    """
    if path is None:
        csv = resources.files("flexarm") / "data" / PACKAGED_RECORD
        text = csv.read_text()
        side = json.loads(
            (resources.files("flexarm") / "data" / PACKAGED_RECORD.replace(".csv", ".json")).read_text()
        )
        source = f"flexarm/data/{PACKAGED_RECORD}"
    else:
        p = Path(path)
        if not p.exists():
            raise ConfigError(f"{p}: no such file")
        sidecar = p.with_suffix(".json")
        if not sidecar.exists():
            raise ConfigError(f"{p}: its sidecar {sidecar.name} is missing (sample rate and controller)")
        text = p.read_text()
        try:
            side = json.loads(sidecar.read_text())
        except json.JSONDecodeError as exc:
            raise ConfigError(f"{sidecar}: invalid JSON: {exc}") from None
        source = str(p)
    header = text.splitlines()[0].strip().split(",") if text else []
    missing = [c for c in _COLUMNS if c not in header]
    if missing:
        raise ConfigError(f"{source}: missing column(s) {', '.join(missing)}; expected {', '.join(_COLUMNS)}")
    try:
        data = np.loadtxt(text.splitlines()[1:], delimiter=",", ndmin=2)
    except ValueError as exc:
        raise ConfigError(f"{source}: unreadable numbers ({exc})") from None
    col = {name: data[:, header.index(name)] for name in _COLUMNS}
    for key in ("sample_rate_hz", "controller"):
        if key not in side:
            raise ConfigError(f"{source}: sidecar has no {key!r}")
    fs = float(side["sample_rate_hz"])
    t = col["time_s"]
    if t.size < 2:
        raise ConfigError(f"{source}: {t.size} samples; a record needs at least 2")
    dt = np.diff(t)
    if not np.allclose(dt, 1.0 / fs, rtol=1e-3, atol=1e-6):
        raise ConfigError(
            f"{source}: the sidecar's sample_rate_hz = {fs} disagrees with the CSV's time "
            f"steps ({float(np.median(dt)):.6g} s, i.e. {1 / float(np.median(dt)):.6g} Hz)"
        )
    for key in ("K1", "K2"):
        if len(side["controller"].get(key, [])) != 4:
            raise ConfigError(f"{source}: sidecar controller.{key} must hold 4 gains")

    def pair(a: str, b: str, scale: float = 1.0) -> FloatArray:
        return np.column_stack([col[a], col[b]]) * scale

    rad = np.pi / 180.0
    return RigRecord(
        t=t - t[0],
        reference=pair("theta11_ref_deg", "theta21_ref_deg", rad),
        hub_angle=pair("theta11_deg", "theta21_deg", rad),
        deflection_angle=pair("theta12_deg", "theta22_deg", rad),
        current_command=pair("im1_cmd_A", "im2_cmd_A"),
        current=pair("im1_A", "im2_A"),
        sample_rate=fs,
        meta=side,
        source=source,
    )
