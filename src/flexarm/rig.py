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

from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ._checks import is_finite_number, is_number
from ._checks import positive as _positive
from .control import LinearController, state_feedback
from .errors import ConfigError, shown

__all__ = ["MIN_ROWS", "PACKAGED_RECORD", "RigRecord", "load_record"]

FloatArray = NDArray[np.float64]
#: The rig record packaged in ``flexarm/data`` (with its JSON sidecar), read by default.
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

    def __post_init__(self) -> None:
        """One line for a record built in memory that no loader would give: the channels (K,) and
        (K, 2) of finite reals, t increasing from its first sample, a finite sample rate > 0, a
        sidecar dict (:func:`load_record` checks all this and more on a file)."""
        where = f"RigRecord {self.source}".rstrip()
        _positive(f"{where}: sample_rate", self.sample_rate, "Hz")
        if not isinstance(self.meta, dict):
            raise ConfigError(f"{where}: meta = {shown(self.meta)}: must be the sidecar, a dict")
        t = np.asarray(self.t)
        if t.ndim != 1 or t.size < 2 or not np.issubdtype(t.dtype, np.floating):
            raise ConfigError(
                f"{where}: t has shape {t.shape}, dtype {t.dtype}; need (K,) floats, K >= 2 (s)"
            )
        K = t.size
        if not np.all(np.isfinite(t)) or not np.all(np.diff(t) > 0):
            raise ConfigError(f"{where}: t must be finite and increasing (s)")
        for name in ("reference", "hub_angle", "deflection_angle", "current_command", "current"):
            a = np.asarray(getattr(self, name))
            if a.shape != (K, 2) or not np.issubdtype(a.dtype, np.floating):
                raise ConfigError(
                    f"{where}: {name} has shape {a.shape}, dtype {a.dtype}; need ({K}, 2) floats"
                )
            if not np.all(np.isfinite(a)):
                k = int(np.flatnonzero(~np.isfinite(a).all(axis=1))[0])
                raise ConfigError(
                    f"{where}: {name} at sample {k} (t = {t[k]:g} s) is {a[k].tolist()}: must be finite"
                )

    def checked_window(self, window: slice | None) -> slice:
        """``window`` (a slice of samples, None: the whole record) as slice(start, stop): step 1,
        at least 2 of the record's samples (negative ends count from its end, as in Python); a
        ConfigError in one line for anything else."""
        K = self.t.size
        if window is None:
            return slice(0, K)
        if not isinstance(window, slice):
            raise ConfigError(
                f"window = {shown(window)}: must be a slice of samples (record.window(start_s, stop_s))"
            )
        if window.step not in (None, 1):
            raise ConfigError(f"window = {window}: step must be 1 (every sample at {self.sample_rate:g} Hz)")
        for end in (window.start, window.stop):
            if end is not None and (isinstance(end, bool) or not isinstance(end, (int, np.integer))):
                raise ConfigError(f"window = {window}: its ends must be sample indices (integers)")
        start, stop, _ = window.indices(K)
        if not (0 <= start and start + 2 <= stop <= K):
            raise ConfigError(f"window = {window}: need at least 2 of the record's {K} samples")
        return slice(start, stop)

    @property
    def duration(self) -> float:
        """s, from the first to the last sample."""
        return float(self.t[-1] - self.t[0])

    def controller(self) -> LinearController:
        """The recorded state feedback (sidecar ``K1``, ``K2``) as a flexarm controller."""
        c = self.meta.get("controller")
        if not isinstance(c, dict) or "K1" not in c or "K2" not in c:
            raise ConfigError(
                f"{self.source or 'RigRecord'}: its sidecar has no controller with gains K1 and K2"
            )
        return state_feedback([c["K1"], c["K2"]], name="rig-lqr")

    def window(self, start: float, stop: float) -> slice:
        """Sample slice for [start, stop) s, checked against the record's length."""
        for name, v in (("start", start), ("stop", stop)):
            if not is_finite_number(v):
                raise ConfigError(f"window {name} = {shown(v)}: must be a finite number of seconds")
        if not 0 <= start < stop:
            raise ConfigError(f"window [{start}, {stop}) s: need 0 <= start < stop")
        if stop > self.duration + 0.5 / self.sample_rate:
            raise ConfigError(
                f"window [{start}, {stop}) s: the record {self.source} is only {self.duration:.3f} s long"
            )
        return slice(int(round(start * self.sample_rate)), int(round(stop * self.sample_rate)))

    def gauge_dead_samples(self) -> tuple[int, ...]:
        """How many samples each gauge channel reads exactly 0 at the start of the record.

        A live strain gauge is never exactly 0 (its bridge and amplifier add noise below the
        channel's resolution), so a leading run of exact zeros is a channel that was not live
        yet: the run's software was estimating the gauge's bias and output 0 meanwhile.
        Quanser's 2011 PSF record reads 0 on gauge 1 for 502 samples (1.004 s) while link 1
        swings through its first move, and on gauge 2 for 102.
        """
        a = self.deflection_angle
        nz = a != 0.0
        return tuple(int(np.argmax(nz[:, j])) if nz[:, j].any() else a.shape[0] for j in range(a.shape[1]))

    def gauge_dead_in(self, window: slice | None = None) -> tuple[int, ...]:
        """:meth:`gauge_dead_samples` within ``window`` (samples from its start; 0 where the channel
        is live throughout it, the window's length where it is dead throughout)."""
        start, stop, _ = (window or slice(None)).indices(self.t.size)
        return tuple(min(max(n - start, 0), max(stop - start, 0)) for n in self.gauge_dead_samples())

    def gauge_zero_until_s(self, window: slice | None = None) -> tuple[float, ...]:
        """:meth:`gauge_dead_in` as :attr:`flexarm.hardware.Sensors.gauge_zero_until_s` of a replay
        over ``window``, s from the window's start."""
        return tuple(n / self.sample_rate for n in self.gauge_dead_in(window))


#: the fewest data rows a record may have
MIN_ROWS = 10
#: the highest sample rate a sidecar may give, Hz
MAX_SAMPLE_RATE_HZ = 1e6
#: the largest magnitude of a recorded angle (deg) or current (A): beyond it a value is no measurement
MAX_VALUE = 1e4
#: how far a time step may be from 1 / sample_rate_hz: this fraction of it, plus 1 us (the CSV's rounding)
_DT_RTOL, _DT_ATOL = 1e-3, 1e-6


def load_record(path: str | Path | None = None) -> RigRecord:
    """Load a rig record (CSV + JSON sidecar of the same name); default: the packaged Quanser run.

    Everything is checked before a record is made: the CSV (UTF-8, at most
    :data:`flexarm._io.MAX_DATA_BYTES`; the columns of the module docstring;
    at least :data:`MIN_ROWS` rows, each a full row of finite numbers; the
    time increasing in uniform steps of 1 / ``sample_rate_hz``), and the
    sidecar (a JSON object; ``sample_rate_hz`` a number in (0,
    :data:`MAX_SAMPLE_RATE_HZ`] Hz; ``controller.K1`` and ``K2`` 4 finite
    gains each; the optional ``controller.current_limit_A`` (A, one or one per joint),
    ``controller.velocity_filter.cutoff_hz`` (Hz) and ``damping``, ``controller.gauge_filter``
    (``cutoff_hz`` Hz, ``damping``, ``discretisation``),
    ``rig_parameters_recorded_with_the_run.Ktg_N_m_per_A`` (N m/A) and
    ``encoder_rad_per_count_at_load`` (rad) of the right types and signs).

    Raises
    ------
    ConfigError
        One line naming the file, the line or key, the value and what is
        allowed.
    """
    from ._io import MAX_DATA_BYTES, parse_json, read_text

    if path is None:
        data_dir = resources.files("flexarm") / "data"
        text = (data_dir / PACKAGED_RECORD).read_text(encoding="utf-8")
        source = f"flexarm/data/{PACKAGED_RECORD}"
        sidecar_name = source.replace(".csv", ".json")
        side = parse_json(
            (data_dir / PACKAGED_RECORD.replace(".csv", ".json")).read_text(encoding="utf-8"), sidecar_name
        )
    else:
        p = Path(path)
        text = read_text(p, limit=MAX_DATA_BYTES)
        sidecar = p.with_suffix(".json")
        if sidecar == p:
            raise ConfigError(f"{p}: give the record's .csv file (its .json sidecar is found beside it)")
        if not sidecar.exists():
            raise ConfigError(f"{p}: its sidecar {sidecar.name} is missing (sample rate and controller)")
        sidecar_name = str(sidecar)
        side = parse_json(read_text(sidecar), sidecar_name)
        source = str(p)
    fs = _check_sidecar(side, sidecar_name)
    col = _read_columns(text, source)
    t = col["time_s"]
    _check_time(t, fs, source, sidecar_name)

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


def sidecar_discretisation(text: Any) -> str | None:
    """A sidecar filter's ``discretisation`` text as a :class:`~flexarm.hardware.Sensors` choice:
    ``"tustin"`` where it begins with "tustin", ``"euler"`` where with "forward euler" or "euler"
    (Quanser's controller, run by Simulink's ode1), None for anything else."""
    t = str(text).lower()
    if t.startswith("tustin"):
        return "tustin"
    return "euler" if t.startswith(("forward euler", "euler")) else None


def _check_sidecar(side: Any, source: str) -> float:
    """The sample rate (Hz) of a sidecar checked all the way down, or a one-line ConfigError."""

    def need(ok: bool, key: str, value: Any, allowed: str) -> None:
        if not ok:
            raise ConfigError(f"{source}: {key} = {shown(value)}: must be {allowed}")

    def need_discretisation(key: str, text: Any) -> None:
        need(
            isinstance(text, str) and sidecar_discretisation(text) is not None,
            key,
            text,
            "a text that begins with 'tustin' or 'forward euler'",
        )

    need(isinstance(side, dict), "the file", side, "a JSON object")
    for key in ("sample_rate_hz", "controller"):
        if key not in side:
            raise ConfigError(f"{source}: sidecar has no {key!r}")
    fs = side["sample_rate_hz"]
    need(
        is_finite_number(fs) and 0 < fs <= MAX_SAMPLE_RATE_HZ,
        "sample_rate_hz",
        fs,
        f"a number > 0 and <= {MAX_SAMPLE_RATE_HZ:g} (Hz)",
    )
    c = side["controller"]
    need(isinstance(c, dict), "controller", c, "a JSON object with K1 and K2")
    for key in ("K1", "K2"):
        g = c.get(key)
        need(
            isinstance(g, list) and len(g) == 4 and all(is_finite_number(x) for x in g),
            f"controller.{key}",
            g,
            "4 finite gains [A/rad, A/rad, A s/rad, A s/rad]",
        )
    if "current_limit_A" in c:
        v = c["current_limit_A"]
        vs = v if isinstance(v, list) and len(v) == 2 else [v]
        need(
            all(is_number(x) and x > 0 for x in vs),
            "controller.current_limit_A",
            v,
            "a number > 0 (A), or one per joint",
        )
    if "velocity_filter" in c:
        vf = c["velocity_filter"]
        need(isinstance(vf, dict), "controller.velocity_filter", vf, "a JSON object")
        for key, unit in (("cutoff_hz", "Hz"), ("damping", "-")):
            if key in vf:
                need(
                    is_finite_number(vf[key]) and vf[key] > 0,
                    f"controller.velocity_filter.{key}",
                    vf[key],
                    f"a finite number > 0 ({unit})",
                )
        if "cutoff_hz" in vf and not vf["cutoff_hz"] < fs / 2:
            need(
                False,
                "controller.velocity_filter.cutoff_hz",
                vf["cutoff_hz"],
                f"below half the sample rate ({fs / 2:g} Hz)",
            )
        if "discretisation" in vf:  # absent: Tustin (validate.rig_sensors)
            need_discretisation("controller.velocity_filter.discretisation", vf["discretisation"])
    if "gauge_filter" in c:  # the gauges' low-pass the record's software ran (validate.record_gauge_chain)
        gf = c["gauge_filter"]
        need(isinstance(gf, dict), "controller.gauge_filter", gf, "a JSON object")
        for key, unit in (("cutoff_hz", "Hz"), ("damping", "-")):
            need(
                is_finite_number(gf.get(key)) and gf[key] > 0,
                f"controller.gauge_filter.{key}",
                gf.get(key),
                f"a finite number > 0 ({unit})",
            )
        need_discretisation("controller.gauge_filter.discretisation", gf.get("discretisation"))
    if "rig_parameters_recorded_with_the_run" in side:
        rp = side["rig_parameters_recorded_with_the_run"]
        where = "rig_parameters_recorded_with_the_run"
        need(isinstance(rp, dict), where, rp, "a JSON object")
        for key, positive, unit in (
            ("Ktg_N_m_per_A", True, "N m/A"),
            ("encoder_rad_per_count_at_load", False, "rad"),
        ):
            if key in rp:
                v = rp[key]
                ok = (
                    isinstance(v, list)
                    and len(v) == 2
                    and all(is_finite_number(x) and (x > 0 if positive else x >= 0) for x in v)
                )
                need(
                    ok,
                    f"{where}.{key}",
                    v,
                    f"2 finite numbers {'> 0' if positive else '>= 0'} ({unit}), one per joint",
                )
    return float(fs)


def _read_columns(text: str, source: str) -> dict[str, FloatArray]:
    """The record's columns by name: every row full, every value a finite number of a sane size."""
    lines = text.splitlines()
    header = [h.strip() for h in lines[0].split(",")] if lines else []
    missing = [c for c in _COLUMNS if c not in header]
    if missing:
        raise ConfigError(f"{source}: missing column(s) {', '.join(missing)}; expected {', '.join(_COLUMNS)}")
    twice = sorted({c for c in _COLUMNS if header.count(c) > 1})
    if twice:
        raise ConfigError(f"{source}: column(s) {', '.join(twice)} given more than once in the header")
    body = lines[1:]
    while body and not body[-1].strip():
        body.pop()
    if len(body) < MIN_ROWS:
        raise ConfigError(f"{source}: {len(body)} data rows; a record needs at least {MIN_ROWS}")
    use = [header.index(c) for c in _COLUMNS]
    if any(line.count(",") != len(header) - 1 for line in body):  # a shifted row would load silently
        _first_bad_row(body, header, use, source)
    try:
        data = np.loadtxt(body, delimiter=",", ndmin=2, usecols=use, dtype=np.float64)
        ok = data.shape == (len(body), len(_COLUMNS))
    except ValueError:
        ok = False
    if not ok:
        _first_bad_row(body, header, use, source)
        raise ConfigError(f"{source}: unreadable numbers")  # pragma: no cover (the scan names the row)
    bad = ~np.isfinite(data)
    if bad.any():
        r, j = np.argwhere(bad)[0]
        rows = int(bad.any(axis=1).sum())
        raise ConfigError(
            f"{source}: line {r + 2}: {_COLUMNS[j]} = {float(data[r, j])!r}: must be a finite number "
            f"({rows} row(s) hold NaN or inf)"
        )
    big = np.abs(data[:, 1:]) > MAX_VALUE
    if big.any():
        r, j = np.argwhere(big)[0]
        raise ConfigError(
            f"{source}: line {r + 2}: {_COLUMNS[j + 1]} = {float(data[r, j + 1])!r}: a recorded angle "
            f"(deg) or current (A) must be at most {MAX_VALUE:g} in size"
        )
    return {name: np.ascontiguousarray(data[:, k]) for k, name in enumerate(_COLUMNS)}


def _first_bad_row(body: list[str], header: list[str], use: list[int], source: str) -> None:
    """Raise a one-line ConfigError for the first row of ``body`` that is not a full row of numbers."""
    for r, line in enumerate(body):
        cells = line.split(",")
        if len(cells) != len(header):
            raise ConfigError(
                f"{source}: line {r + 2}: {len(cells)} cells; the header has {len(header)} columns"
            )
        for j in use:
            try:
                float(cells[j])
            except ValueError:
                raise ConfigError(
                    f"{source}: line {r + 2}: {header[j]} = {shown(cells[j].strip())}: not a number"
                ) from None


def _check_time(t: FloatArray, fs: float, source: str, sidecar: str) -> None:
    """The time column increases in steps of 1 / ``fs`` (within 0.1 % + 1 us), or a one-line ConfigError."""
    dt = np.diff(t)
    back = np.flatnonzero(dt <= 0)
    if back.size:
        k = int(back[0])
        raise ConfigError(
            f"{source}: line {k + 3}: time_s = {float(t[k + 1])!r} is not after the previous "
            f"{float(t[k])!r}; time must increase"
        )
    Ts = 1.0 / fs
    off = np.abs(dt - Ts) > _DT_RTOL * Ts + _DT_ATOL
    if not off.any():
        return
    med = float(np.median(dt))
    if abs(med - Ts) > _DT_RTOL * Ts + _DT_ATOL:
        raise ConfigError(
            f"{source}: the sidecar's sample_rate_hz = {fs} disagrees with the CSV's time "
            f"steps ({med:.6g} s, i.e. {1 / med:.6g} Hz)"
        )
    k = int(np.flatnonzero(off)[0])
    raise ConfigError(
        f"{source}: line {k + 3}: time step {dt[k]:.6g} s from the previous row; the samples must be "
        f"uniform, 1 / sample_rate_hz = {Ts:.6g} s ({sidecar}) within 0.1 %"
    )
