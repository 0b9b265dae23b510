"""Shared fixtures: a few arms that exercise the model's structure; the paper's study, run once."""

from __future__ import annotations

import contextlib
import io
from pathlib import Path

import numpy as np
import pytest

from flexarm import Arm, ArmModel, Hub, Link, Payload, preset


def three_link_arm() -> Arm:
    """An arbitrary 3-link arm with hub masses, housings and 1-2 modes per link."""
    return Arm(
        name="three-link",
        links=(
            Link(length=0.5, mass=0.4, flexural_rigidity=12.0, modes=2, damping_ratio=0.02),
            Link(length=0.35, mass=0.2, flexural_rigidity=3.0, modes=1, damping_ratio=0.01),
            Link(length=0.25, mass=0.1, flexural_rigidity=0.8, modes=2, damping_ratio=0.0),
        ),
        hubs=(
            Hub(inertia=0.05),
            Hub(inertia=0.004, mass=0.6, housing_inertia=0.002, rotor_inertia=0.003),
            Hub(inertia=0.001, mass=0.3, housing_inertia=0.0005),
        ),
        payload=Payload(mass=0.12, inertia=2e-5),
    )


@pytest.fixture
def procs():
    """Started CLI processes (the test appends them), killed and reaped at the end whatever happened
    (:func:`processes.reap`)."""
    from processes import reap

    started: list = []
    yield started
    reap(started)


def pytest_collection_modifyitems(session, config, items) -> None:
    """The documentation build first: one ~3 min subprocess, the longest test by far. Started first,
    it runs beside the rest on two workers (pytest-xdist) instead of after them."""
    items.sort(key=lambda item: item.path.name != "test_docs.py")


ARMS = {
    "quanser-2dsfl": lambda: preset("quanser-2dsfl"),
    "quanser-3modes": lambda: preset("quanser-2dsfl").with_modes(3),
    "three-link": three_link_arm,
    "one-link": lambda: Arm(
        links=(Link(length=0.4, mass=0.3, flexural_rigidity=5.0, modes=3),),
        hubs=(Hub(inertia=0.02),),
        payload=Payload(mass=0.05, inertia=1e-5),
    ),
}


@pytest.fixture
def three_links() -> Arm:
    """:func:`three_link_arm`."""
    return three_link_arm()


@pytest.fixture(params=sorted(ARMS))
def model(request) -> ArmModel:
    return ArmModel(ARMS[request.param]())


def free_motion(model: ArmModel, x0: np.ndarray, duration: float, samples: int = 21, tol: float = 1e-12):
    """The unforced arm from x0 = [q; q'] over ``duration`` s (DOP853, rtol = atol = ``tol``): the
    states (samples, 2n) and the total energy kinetic + potential (samples,) J at them."""
    from scipy.integrate import solve_ivp

    n = model.n_coordinates
    sol = solve_ivp(
        lambda t, x: model.state_derivative(x),
        (0.0, duration),
        x0,
        method="DOP853",
        rtol=tol,
        atol=tol,
        t_eval=np.linspace(0.0, duration, samples),
    )
    assert sol.success, sol.message
    X = sol.y.T
    return X, np.array([sum(model.energy(x[:n], x[n:])) for x in X])


def random_state(model: ArmModel, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """A random configuration (angles within +-pi, deflections of a few cm) and velocity."""
    N, n = model.n_links, model.n_coordinates
    q = np.concatenate([rng.uniform(-np.pi, np.pi, N), rng.normal(0, 0.02, n - N)])
    qd = np.concatenate([rng.normal(0, 2.0, N), rng.normal(0, 0.3, n - N)])
    return q, qd


@pytest.fixture(scope="session")
def reproduced(tmp_path_factory) -> tuple[Path, str]:
    """``flexarm reproduce --out DIR`` run once for the session: (DIR, what it printed on stdout).

    The study takes ~15 s; the tests that only read its files and its printed table share one run
    (tests/test_cli.py, tests/test_report.py). Nothing may write into DIR.
    """
    from flexarm.cli import main

    out = tmp_path_factory.mktemp("reproduce") / "results"
    printed = io.StringIO()
    with contextlib.redirect_stdout(printed):
        assert main(["reproduce", "--out", str(out)]) == 0
    return out, printed.getvalue()
