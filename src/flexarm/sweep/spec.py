"""Sweep files: parsing and validation, each case's drawn values and noise seed, applied to the setup."""

from __future__ import annotations

import hashlib
import math
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np

from .._io import parse_toml, read_text
from ..errors import ConfigError, unknown_choice
from ..model import ArmModel
from ..scenario import SCENARIOS, Scenario, StudySetup, load_scenario
from ..signals import Sinusoid
from ..variants import VARIABLES, vary

#: The parameters a sweep can vary: name -> (what, unit of an absolute value).
#: With ``relative = true`` (the default) a drawn value multiplies the scenario's own value
#: (its truth plant's: the paper scenario's payload is already 1.5 x nominal).
PARAMETERS: dict[str, tuple[str, str]] = {
    "payload_mass": ("mass of the truth payload", "kg"),
    "payload_inertia": ("inertia of the truth payload", "kg m^2"),
    "stiffness": ("EI of every link of the truth plant", "N m^2"),
    "damping": ("modal damping ratio of every link of the truth plant", "-"),
    "viscous_friction": ("hub viscous friction of every joint", "N m s/rad"),
    "coulomb_friction": ("hub Coulomb friction of every joint", "N m"),
    "disturbance": ("amplitude of every joint's disturbance torque", "N m"),
}
#: Every distribution a ``[vary.NAME]`` table can draw from: name -> its keys.
DISTRIBUTIONS = {
    "uniform": ("low", "high"),
    "log-uniform": ("low", "high"),
    "normal": ("mean", "std"),
    "grid": ("low", "high", "points"),
    "list": ("values",),
}
_SWEEP_KEYS = ("name", "scenario", "cases", "seed", "columns", "max_rows")
#: The most result rows (cases x columns) a sweep may have unless its file raises ``max_rows``:
#: each row is about ROW_BYTES in the results file (measured on the paper scenario's rows),
#: and ``sweep-report`` holds every row in memory.
MAX_ROWS = 1_000_000
ROW_BYTES = 1300


@dataclass(frozen=True)
class SweepSpec:
    """A validated sweep file (see the module docstring). ``sha256`` hashes its text."""

    name: str
    scenario: Scenario
    cases: int
    seed: int
    columns: tuple[str, ...]
    vary: dict[str, dict[str, Any]]
    text: str
    source: str
    sha256: str
    #: the base scenario built (parse_sweep builds it to check the columns): what cases start from
    setup: StudySetup = field(compare=False, repr=False)

    @property
    def grid(self) -> list[tuple[str, list[float]]]:
        """The grid and list parameters with their values, in name order (a full factorial)."""
        out = []
        for name in sorted(self.vary):
            v = self.vary[name]
            if v["distribution"] == "grid":
                out.append((name, np.linspace(v["low"], v["high"], int(v["points"])).tolist()))
            elif v["distribution"] == "list":
                out.append((name, [float(x) for x in v["values"]]))
        return out


def _bad(source: str, where: str, msg: str) -> ConfigError:
    return ConfigError(f"{source}: {where}: {msg}")


def _check_vary(source: str, name: str, v: Any) -> dict[str, Any]:
    where = f"vary.{name}"
    if name not in PARAMETERS:
        raise unknown_choice(f"parameter [vary.{name}] in {source}; the", name, PARAMETERS)
    if not isinstance(v, dict) or "distribution" not in v:
        raise _bad(source, where, f"needs distribution = one of {', '.join(DISTRIBUTIONS)}")
    dist = v["distribution"]
    if dist not in DISTRIBUTIONS:
        raise unknown_choice(f"{where}.distribution in {source}:", dist, DISTRIBUTIONS)
    valid = ["distribution", "relative", *DISTRIBUTIONS[dist]]
    for key in v:
        if key not in valid:
            raise unknown_choice(f"key in [{where}] ({dist}) of {source}:", key, valid)
    for key in DISTRIBUTIONS[dist]:
        if key not in v:
            raise _bad(source, where, f"a {dist} distribution needs {', '.join(DISTRIBUTIONS[dist])}")
    rel = v.get("relative", True)
    if not isinstance(rel, bool):
        raise _bad(source, where, f"relative = {rel!r}: must be true or false")

    def num(key: str) -> float:
        x = v[key]
        if isinstance(x, bool) or not isinstance(x, (int, float)) or not math.isfinite(x):
            raise _bad(source, where, f"{key} = {x!r}: must be a finite number")
        return float(x)

    if dist in ("uniform", "log-uniform", "grid"):
        lo, hi = num("low"), num("high")
        if not lo < hi:
            raise _bad(source, where, f"low = {lo} must be below high = {hi}")
        if dist == "log-uniform" and lo <= 0:
            raise _bad(source, where, f"low = {lo}: a log-uniform distribution needs low > 0")
        if lo < 0:
            raise _bad(source, where, f"low = {lo}: {name} cannot be negative")
        if dist == "grid" and (not isinstance(v["points"], int) or v["points"] < 2):
            raise _bad(source, where, f"points = {v['points']!r}: must be an integer >= 2")
    elif dist == "normal":
        if num("std") <= 0:
            raise _bad(source, where, f"std = {v['std']}: must be > 0")
        num("mean")
    else:
        vals = v["values"]
        if (
            not isinstance(vals, list)
            or not vals
            or not all(isinstance(x, (int, float)) and x >= 0 for x in vals)
        ):
            raise _bad(source, where, f"values = {vals!r}: must be a non-empty list of numbers >= 0")
    return {**v, "relative": rel}


def _check_finite(source: str, value: Any, where: str = "") -> None:
    """Refuse inf and nan (TOML has both) anywhere in a sweep file, naming the key."""
    if isinstance(value, float) and not math.isfinite(value):
        raise ConfigError(f"{source}: {where} = {value}: must be a finite number")
    if isinstance(value, dict):
        for k, v in value.items():
            _check_finite(source, v, f"{where}.{k}" if where else str(k))
    elif isinstance(value, list):
        for i, v in enumerate(value):
            _check_finite(source, v, f"{where}[{i}]")


def _check_budget(source: str, sw: dict[str, Any], cases: int, columns: int) -> None:
    """Refuse more than ``sweep.max_rows`` (default :data:`MAX_ROWS`) result rows, with the estimate."""
    limit = sw.get("max_rows", MAX_ROWS)
    if isinstance(limit, bool) or not isinstance(limit, int) or limit < 1:
        raise ConfigError(f"{source}: sweep.max_rows = {limit!r}: must be an integer >= 1")
    rows = cases * columns
    if rows > limit:
        raise ConfigError(
            f"{source}: sweep.cases = {cases} x {columns} columns = {rows:.3g} result rows "
            f"(about {_size(rows * ROW_BYTES)} of results file) is above the limit of {limit} rows; "
            "set sweep.max_rows to allow more"
        )


def _size(n_bytes: float) -> str:
    """``n_bytes`` in kB, MB, ... (powers of 1000), 3 significant digits."""
    for unit in ("B", "kB", "MB", "GB", "TB"):
        if n_bytes < 1000:
            return f"{n_bytes:.3g} {unit}"
        n_bytes /= 1000
    return f"{n_bytes:.3g} PB"


def parse_sweep(text: str, source: str = "sweep", base_dir: Path | None = None) -> SweepSpec:
    """Validate a sweep file's text (one-line :class:`ConfigError` for anything wrong)."""
    data = parse_toml(text, source)
    # [override.*] holds scenario keys, which the scenario checks itself (current_limit_a = inf is
    # its "no limit"); the sweep's own values are all finite
    _check_finite(source, {k: v for k, v in data.items() if k != "override"})
    for sec in data:
        if sec not in ("sweep", "override", "vary"):
            raise unknown_choice(f"section in {source}:", sec, ["sweep", "override", "vary"])
    sw = data.get("sweep")
    if not isinstance(sw, dict):
        raise ConfigError(f"{source}: missing [sweep] table (keys: {', '.join(_SWEEP_KEYS)})")
    for key in sw:
        if key not in _SWEEP_KEYS:
            raise unknown_choice(f"key in [sweep] of {source}:", key, _SWEEP_KEYS)
    cases = sw.get("cases")
    if isinstance(cases, bool) or not isinstance(cases, int) or cases < 1:
        raise ConfigError(f"{source}: sweep.cases = {cases!r}: must be an integer >= 1")
    seed = sw.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise ConfigError(f"{source}: sweep.seed = {seed!r}: must be an integer >= 0")
    scen = sw.get("scenario", "paper")
    if not isinstance(scen, str):
        raise ConfigError(f"{source}: sweep.scenario = {scen!r}: must be a scenario name or a path")
    if scen not in SCENARIOS and base_dir is not None and not Path(scen).is_absolute():
        scen = str(base_dir / scen)
    scenario = load_scenario(scen)
    for sec, values in data.get("override", {}).items():
        if not isinstance(values, dict):
            raise ConfigError(f"{source}: [override.{sec}] must be a table of scenario keys")
        scenario = scenario.with_values(sec, **values)
    setup = scenario.build()
    cols = sw.get("columns", list(setup.controllers))
    if not isinstance(cols, list) or not cols:
        raise ConfigError(f"{source}: sweep.columns = {cols!r}: must be a non-empty list")
    for c in cols:
        if c not in setup.controllers:
            raise unknown_choice(f"column in sweep.columns of {source}:", c, setup.controllers)
    vary = {name: _check_vary(source, name, v) for name, v in data.get("vary", {}).items()}
    spec = SweepSpec(
        name=str(sw.get("name", Path(source).stem)),
        scenario=scenario,
        cases=cases,
        seed=seed,
        columns=tuple(cols),
        vary=vary,
        text=text,
        source=source,
        sha256=hashlib.sha256((text + scenario.sha256).encode()).hexdigest(),
        setup=setup,
    )
    _check_budget(source, sw, cases, len(cols))
    g = math.prod(len(vals) for _, vals in spec.grid)
    if cases % g:
        raise ConfigError(f"{source}: sweep.cases = {cases}: must be a multiple of the grid's {g} points")
    return spec


def load_sweep(path: str | Path) -> SweepSpec:
    """Read and validate a sweep file."""
    p = Path(path)
    return parse_sweep(read_text(p), str(p), p.parent)


def case_values(spec: SweepSpec, case_id: int) -> dict[str, float]:
    """The parameter values of case ``case_id`` (factors or absolute, as the file says) and its noise seed."""
    if not 0 <= case_id < spec.cases:
        raise ConfigError(f"case {case_id}: the sweep has cases 0 to {spec.cases - 1}")
    rng = np.random.default_rng(np.random.SeedSequence([spec.seed, case_id]))
    out: dict[str, float] = {}
    grid = spec.grid
    if grid:
        idx = np.unravel_index(case_id % math.prod(len(v) for _, v in grid), [len(v) for _, v in grid])
        for (name, vals), i in zip(grid, idx):
            out[name] = float(vals[int(i)])
    for name in sorted(spec.vary):
        v = spec.vary[name]
        d = v["distribution"]
        if d == "uniform":
            out[name] = float(rng.uniform(v["low"], v["high"]))
        elif d == "log-uniform":
            out[name] = float(np.exp(rng.uniform(math.log(v["low"]), math.log(v["high"]))))
        elif d == "normal":
            out[name] = float(max(0.0, rng.normal(v["mean"], v["std"])))  # physical values are >= 0
    out["noise_seed"] = int(rng.integers(2**31 - 1))
    return out


def apply_values(spec: SweepSpec, values: dict[str, float]) -> StudySetup:
    """The sweep's setup with a case's values applied to the truth plant, drives, disturbance and
    noise seed."""
    setup = spec.setup

    def val(name: str, nominal: float) -> float:
        x = values[name]
        return x * nominal if spec.vary[name]["relative"] else x

    arm_drive = {k: values[k] for k in VARIABLES if k in values}
    arm, drives = vary(
        setup.plant.arm,
        setup.drives,
        **arm_drive,
        absolute=[k for k in arm_drive if not spec.vary[k]["relative"]],
    )
    plant = setup.plant if arm is setup.plant.arm else ArmModel(arm)
    dist = setup.disturbance
    if "disturbance" in values:
        dist = [Sinusoid(val("disturbance", s.amplitude), s.frequency_hz, s.phase, s.offset) for s in dist]
    return replace(setup, plant=plant, drives=drives, disturbance=dist, seed=int(values["noise_seed"]))
