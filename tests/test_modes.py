"""Clamped-mass beam modes: physical facts against closed forms and limits."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.optimize import brentq

from flexarm import frequency_roots, link_modes
from oracles import rayleigh_ritz_frequencies

# every mode's roots and shape come from LAPACK (determinants and SVDs of the boundary matrix)
pytestmark = pytest.mark.blas

# Roots of 1 + cos(x) cosh(x) = 0 (clamped-free), to 10 digits (Blevins, Table 8-1).
CLAMPED_FREE = [1.8751040687, 4.6940911330, 7.8547574382]


def _roots(f, n, lo=0.5, step=0.05):
    out, a = [], lo
    while len(out) < n:
        if f(a) * f(a + step) < 0:
            out.append(brentq(f, a, a + step, xtol=1e-14))
        a += step
    return np.array(out)


def test_clamped_free_roots_to_1e6():
    lam = frequency_roots(3)
    assert np.max(np.abs(lam - CLAMPED_FREE)) < 1e-6
    # and they are roots of the textbook equation itself
    assert np.max(np.abs(1 + np.cos(lam) * np.cosh(lam)) / np.cosh(lam)) < 1e-12


@pytest.mark.parametrize("mu", [1e4, 1e6])
def test_tip_mass_to_infinity_gives_clamped_pinned(mu):
    # higher roots -> tan x = tanh x (clamped-pinned); the first root -> a mass on the
    # beam's static tip stiffness 3 EI / l^3, i.e. lambda^4 mu -> 3. Errors are O(1/mu).
    pinned = _roots(lambda x: np.sin(x) - np.cos(x) * np.tanh(x), 2, lo=3.0)
    lam = frequency_roots(3, mu=mu)
    assert np.max(np.abs(lam[1:] - pinned)) < 10.0 / mu
    assert abs(lam[0] ** 4 * mu - 3.0) < 100.0 / mu


@pytest.mark.parametrize("j", [1e4, 1e6])
def test_tip_inertia_to_infinity_gives_clamped_sliding(j):
    # phi'(l) = 0 and phi'''(l) = 0: tan x + tanh x = 0; the first root -> an inertia on the
    # beam's tip rotational stiffness EI / l (free tip displacement), lambda^4 j -> 1.
    sliding = _roots(lambda x: np.sin(x) + np.cos(x) * np.tanh(x), 2, lo=1.7)
    lam = frequency_roots(3, j=j)
    assert np.max(np.abs(lam[1:] - sliding)) < 10.0 / j
    assert abs(lam[0] ** 4 * j - 1.0) < 100.0 / j


def test_both_to_infinity_gives_clamped_clamped():
    clamped = _roots(lambda x: np.cos(x) - 1.0 / np.cosh(x), 1, lo=3.0)
    lam = frequency_roots(3, mu=1e8, j=1e8)
    assert abs(lam[2] - clamped[0]) < 1e-6


@pytest.fixture
def loaded():
    # a Quanser-like link 1 carrying a heavy stage at its tip
    return link_modes(0.201, 0.15268, 2.6905, 5, tip_mass=1.578, tip_inertia=0.010045)


def test_modes_orthonormal_with_tip_load(loaded):
    eye = np.eye(loaded.n)
    np.testing.assert_allclose(loaded.generalised_mass() / loaded.mass, eye, atol=1e-12)
    np.testing.assert_allclose(
        loaded.stiffness_matrix() / (loaded.mass * loaded.omega[:, None] * loaded.omega[None, :]),
        eye,
        atol=1e-10,
    )


def test_boundary_conditions_hold(loaded):
    l, EI = loaded.length, loaded.EI
    w2 = loaded.omega**2
    scale = float(np.abs(loaded.shape(l * np.linspace(0, 1, 11), 3)).max())
    for d in (0, 1):
        assert np.all(np.abs(loaded.shape(0.0, d)) < 1e-12 * scale * l ** (3 - d))
    # each residual is relative to the size of the third derivative (the largest term)
    np.testing.assert_allclose(
        EI * loaded.shape(l, 2),
        w2 * loaded.tip_inertia * loaded.shape(l, 1),
        rtol=1e-10,
        atol=1e-12 * EI * scale * l,
    )
    np.testing.assert_allclose(
        EI * loaded.shape(l, 3),
        -w2 * loaded.tip_mass * loaded.shape(l, 0),
        rtol=1e-10,
        atol=1e-12 * EI * scale,
    )


def test_frequencies_agree_with_rayleigh_ritz(loaded):
    # A second derivation: Rayleigh-Ritz on polynomial trial functions (tests/oracles.py), tip mass and
    # inertia included. Ritz frequencies bound the exact ones from above, and the trial spaces are nested:
    # with 8 functions modes 3-5 are still 7e-9, 9e-7 and 2e-3 high (a real bound to check); with 20 the
    # fifth mode's truncation error is below round-off (2e-13 at 16 functions, 1e-10 at 14), so all five
    # modes agree to 1e-10, which leaves room for the eigenvalue round-off, eps (omega_5 / omega_1)^2 < 1e-11.
    args = (loaded.length, loaded.mass, loaded.EI, loaded.tip_mass, loaded.tip_inertia)
    coarse = rayleigh_ritz_frequencies(*args, 8)[: loaded.n]
    fine = rayleigh_ritz_frequencies(*args, 20)[: loaded.n]
    assert np.all(coarse >= loaded.omega * (1 - 1e-12))
    np.testing.assert_allclose(loaded.omega, fine, rtol=1e-10)


def test_rigid_link_has_no_modes():
    md = link_modes(0.2, 0.05, 1.0, 0)
    assert md.n == 0 and md.omega.shape == (0,)
