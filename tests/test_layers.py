"""The package's layers: no module imports one above it (read from the source, imports in functions too).

The layers, bottom up, as the README's layout table lists them: the foundations (errors, file I/O,
checks, the compiled observer calling convention), parameters and modes, the model and the hardware,
presets and variants, controllers and the compiled loop, observers and linear analysis, results
and loop selection, the simulator, rig records with replay and identification, scenarios, metrics
and studies, the paper's study, runs and sweeps, and the command line on top.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

SRC = Path(__file__).resolve().parents[1] / "src" / "flexarm"

#: the layers, bottom up: a module imports only modules of layers below its own; a new module must be
#: placed here
ORDER: list[list[str]] = [
    ["errors"],
    ["_io", "_checks", "_numba_cache", "_observer_abi", "_orphans", "_kernels", "measurement"],
    ["report", "_boundary", "_outdir", "params", "modes", "signals", "sweep.fingerprint"],
    ["model", "hardware"],
    ["presets", "variants", "_sampled"],
    ["control", "_simkernel"],
    ["observers.base", "analysis"],
    ["observers.composite", "observers.eso", "observers.smo", "observers.super_twisting", "observers.levant"],
    ["observers"],
    ["results", "_loops"],
    ["simulate"],
    ["rig"],
    ["validate"],
    ["identify"],
    ["scenario"],
    ["metrics", "sweep.spec"],
    ["study", "sweep.store"],
    ["paper", "runs", "sweep.case", "sweep.reporting"],
    ["sweep.local", "sweep.cluster"],
    ["sweep.run"],
    ["sweep"],
    ["cli._args"],
    ["cli.model", "cli.rig", "cli.runs", "cli.study", "cli.sweep"],
    ["cli"],
    ["cli.__main__"],
]
LAYERS: dict[str, int] = {m: k for k, layer in enumerate(ORDER) for m in layer}


def _modules() -> dict[str, Path]:
    out = {}
    for p in sorted(SRC.rglob("*.py")):
        parts = list(p.relative_to(SRC).with_suffix("").parts)
        if parts[-1] == "__init__":
            parts = parts[:-1]
        out[".".join(parts)] = p
    return out


def _imports(name: str, path: Path, known: set[str]) -> set[str]:
    """The flexarm modules ``name`` imports (relative names, at any depth of the file)."""
    package = name.split(".") if path.name == "__init__.py" else name.split(".")[:-1]
    found: set[str] = set()
    for node in ast.walk(ast.parse(path.read_text())):
        targets: list[str] = []
        if isinstance(node, ast.ImportFrom):
            if node.level:
                base = package[: len(package) - (node.level - 1)]
            elif (node.module or "").startswith("flexarm"):
                base = []
            else:
                continue
            mod = ".".join(base + ([node.module] if node.module else []))
            mod = mod.removeprefix("flexarm").lstrip(".")
            targets = [f"{mod}.{a.name}".lstrip(".") for a in node.names] + ([mod] if node.module else [])
        elif isinstance(node, ast.Import):
            targets = [
                a.name.removeprefix("flexarm").lstrip(".") for a in node.names if a.name.startswith("flexarm")
            ]
        found |= {t for t in targets if t in known}
    return found - {name, ""}


MODULES = _modules()


def test_every_module_has_a_layer():
    missing = sorted(set(MODULES) - set(LAYERS) - {""})
    assert not missing, f"place these modules in tests/test_layers.py LAYERS: {missing}"
    assert not sorted(set(LAYERS) - set(MODULES)), "LAYERS names modules that no longer exist"


@pytest.mark.parametrize("name", sorted(set(MODULES) - {""}))
def test_no_module_imports_one_above_it(name):
    deps = _imports(name, MODULES[name], set(MODULES))
    above = [f"{d} (layer {LAYERS[d]})" for d in sorted(deps) if LAYERS[d] >= LAYERS[name]]
    assert not above, f"{name} (layer {LAYERS[name]}) imports {', '.join(above)}"
