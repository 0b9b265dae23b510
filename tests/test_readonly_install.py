"""A read-only install with a read-only HOME runs (flexarm._numba_cache).

numba's ``cache=True`` needs a writable cache location at import. The tests
run a copy of the package in a subprocess where no default location can be
written. They usually run as root, which ignores permission bits, so
unwritability is made another way that holds for any user: each package
directory's ``__pycache__`` is a regular file, and ``HOME`` and
``XDG_CACHE_HOME`` lie under a regular file, so creating a directory there
fails (NotADirectoryError), the same OSError path numba's locators take
for a read-only file system.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path

import pytest

import flexarm
from flexarm import _numba_cache

RUN = (
    "import sys, tempfile\n"
    "site, blocked_tmp, *argv = sys.argv[1:]\n"
    "if blocked_tmp:\n"
    "    tempfile.tempdir = blocked_tmp  # no usable temporary directory either\n"
    "import flexarm\n"
    "assert flexarm.__file__.startswith(site), flexarm.__file__  # the read-only copy, not the install\n"
    "from flexarm.cli import main\n"
    "sys.exit(main(argv))\n"
)


@pytest.fixture(scope="module")
def readonly(tmp_path_factory):
    root = tmp_path_factory.mktemp("readonly")
    site = root / "site"
    shutil.copytree(
        Path(flexarm.__file__).parent, site / "flexarm", ignore=shutil.ignore_patterns("__pycache__")
    )
    packages = [d for d in (site / "flexarm").rglob("*") if d.is_dir()] + [site / "flexarm"]
    for d in packages:
        if (d / "__init__.py").is_file():
            (d / "__pycache__").write_text("")  # a file: numba (and Python) cannot make the directory
    blocker = root / "blocker"
    blocker.write_text("")
    return site, blocker


def _run(site: Path, blocker: Path, tmp: Path, *argv: str, no_temporary: bool = False, **extra: str):
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env.update(
        HOME=str(blocker / "home"),
        XDG_CACHE_HOME=str(blocker / "cache"),
        TMPDIR=str(tmp),
        PYTHONPATH=str(site),
        **extra,
    )
    blocked_tmp = str(blocker / "tmp") if no_temporary else ""
    return subprocess.run(
        [sys.executable, "-c", RUN, str(site), blocked_tmp, *argv],
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )


def _cache_dir(tmp: Path) -> Path:
    return tmp / f"flexarm-numba-cache-{os.getuid()}"


@pytest.fixture
def tmp(tmp_path):
    d = tmp_path / "tmp"
    d.mkdir()
    return d


@pytest.mark.slow
def test_version_runs_and_says_where_it_caches(readonly, tmp):
    site, blocker = readonly
    r = _run(site, blocker, tmp, "--version")
    assert r.returncode == 0, r.stderr
    assert r.stdout == f"flexarm {flexarm.__version__}\n"
    assert r.stderr.count("\n") == 1  # one line, nothing else (no traceback, no warning)
    assert r.stderr.startswith("flexarm: cannot write ")
    assert r.stderr.endswith(f"caching compiled code in {_cache_dir(tmp)}\n")
    assert _cache_dir(tmp).stat().st_mode & 0o777 == 0o700  # private: cached kernels are code


@pytest.mark.slow
def test_modes_compiles_into_the_fallback_cache_and_writes_nothing_in_the_package(readonly, tmp):
    site, blocker = readonly
    r = _run(site, blocker, tmp, "modes")
    assert r.returncode == 0, r.stderr
    assert "joints locked" in r.stdout
    assert r.stderr.count("\n") == 1 and "caching compiled code in" in r.stderr
    assert list(_cache_dir(tmp).rglob("*.nbi"))  # numba's cache index files: the kernels were cached there
    assert all(p.is_file() for p in site.rglob("__pycache__"))  # nothing written into the install


@pytest.mark.slow
def test_with_no_writable_place_at_all_modes_runs_uncached(readonly, tmp):
    site, blocker = readonly
    r = _run(site, blocker, tmp, "modes", no_temporary=True)
    assert r.returncode == 0, r.stderr
    assert r.stderr.count("\n") == 1 and r.stderr.endswith("compiling without a cache\n")
    assert r.stdout == _installed("modes").stdout  # the same numbers as the ordinary install's
    assert list(tmp.iterdir()) == []


@pytest.mark.slow
def test_a_writable_numba_cache_dir_of_the_users_is_used_silently(readonly, tmp):
    site, blocker = readonly
    r = _run(site, blocker, tmp, "--version", NUMBA_CACHE_DIR=str(tmp / "mine"))
    assert r.returncode == 0 and r.stderr == ""
    assert list((tmp / "mine").iterdir())  # numba's own locator made its directories there
    assert not _cache_dir(tmp).exists()


@pytest.mark.slow
def test_an_unwritable_numba_cache_dir_of_the_users_is_named_in_the_note(readonly, tmp):
    site, blocker = readonly
    r = _run(site, blocker, tmp, "--version", NUMBA_CACHE_DIR=str(blocker / "numba"))
    assert r.returncode == 0, r.stderr
    assert r.stderr.startswith(f"flexarm: cannot write NUMBA_CACHE_DIR={blocker / 'numba'}, ")
    assert r.stderr.endswith(f"caching compiled code in {_cache_dir(tmp)}\n") and r.stderr.count("\n") == 1


def _installed(*argv: str) -> subprocess.CompletedProcess:
    code = "import sys\nfrom flexarm.cli import main\nsys.exit(main(sys.argv[1:]))\n"
    return subprocess.run([sys.executable, "-c", code, *argv], capture_output=True, text=True, timeout=600)


@pytest.mark.slow
def test_a_writable_install_is_left_to_numba_and_prints_nothing():
    r = _installed("--version")
    assert r.returncode == 0 and r.stderr == ""


@pytest.mark.skipif(not hasattr(os, "getuid"), reason="POSIX ownership and modes")
@pytest.mark.parametrize("make", ["world-writable", "symlink"])
def test_a_temporary_cache_directory_others_could_write_is_refused(tmp_path, monkeypatch, make):
    monkeypatch.setattr(tempfile, "tempdir", str(tmp_path))
    target = tmp_path / f"flexarm-numba-cache-{os.getuid()}"
    if make == "world-writable":
        target.mkdir()
        target.chmod(0o777)
    else:
        (tmp_path / "elsewhere").mkdir(mode=0o700)
        target.symlink_to(tmp_path / "elsewhere")
    assert _numba_cache._private_temporary() is None
    target.unlink() if target.is_symlink() else target.rmdir()
    assert _numba_cache._private_temporary() == str(target)  # made afresh: ours, 0o700


def test_a_kernel_is_recompiled_when_any_kernel_source_changes(tmp_path):
    # numba stamps a cached kernel with its own file only, so run_loop (in _simkernel.py), which
    # inlines _kernels.accelerations, kept a stale compiled body after only _kernels.py changed.
    # flexarm's kernels are stamped with a digest of every source that defines compiled code.
    from flexarm import _kernels, _simkernel

    for f in (_kernels.accelerations, _simkernel.run_loop):
        loc = f._cache._impl.locator
        assert type(loc).__name__.startswith("Flexarm")
        assert loc.get_source_stamp()[1] == _numba_cache.kernel_digest()
    root = tmp_path / "pkg"
    root.mkdir()
    (root / "a.py").write_text("from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x + 1\n")
    (root / "b.py").write_text("X = 1\n")
    d0 = _numba_cache.kernel_digest(root)
    (root / "b.py").write_text("X = 2\n")  # no compiled code in it: no recompilation
    assert _numba_cache.kernel_digest(root) == d0
    (root / "a.py").write_text("from numba import njit\n@njit(cache=True)\ndef f(x):\n    return x + 2\n")
    assert _numba_cache.kernel_digest(root) != d0


def test_numba_code_outside_flexarm_keeps_numbas_own_cache_stamp(tmp_path, monkeypatch):
    import importlib

    (tmp_path / "elsewhere_kernel.py").write_text(
        "from numba import njit\n@njit(cache=True)\ndef g(x):\n    return 2 * x\n"
    )
    monkeypatch.syspath_prepend(str(tmp_path))
    mod = importlib.import_module("elsewhere_kernel")
    assert mod.g(2) == 4
    assert not type(mod.g._cache._impl.locator).__name__.startswith("Flexarm")


E2E = (
    "import sys\n"
    "import flexarm\n"
    "assert flexarm.__file__.startswith(sys.argv[1]), flexarm.__file__\n"
    "from flexarm import Arm, Hub, Link, simulate\n"
    "from flexarm.control import open_loop\n"
    "from flexarm.hardware import Drive\n"
    "from flexarm.signals import Sinusoid\n"
    "link = Link(length=0.3, mass=0.1, flexural_rigidity=2.0, modes=1)\n"
    "arm = Arm(links=(link,), hubs=(Hub(inertia=0.01),))\n"
    "res = simulate(arm, controller=open_loop(1), drives=(Drive(ktg=1.0),), duration=0.02,\n"
    "               disturbance=[Sinusoid(0.1, 1.0)])\n"
    "print(repr(float(res.q[-1, 0])))\n"
)


@pytest.mark.slow
def test_an_edit_to_the_model_kernel_reaches_the_cached_simulator_loop(tmp_path):
    # The regression itself, end to end (two compilations, about 75 s): a copy of the package runs a
    # simulation (its kernels compiled and cached in its own __pycache__), then _kernels.py is edited
    # so that the joint torque counts twice, and the same simulation must see it, although
    # _simkernel.py, whose cached loop inlines the edited function, did not change.
    site = tmp_path / "site"
    shutil.copytree(
        Path(flexarm.__file__).parent, site / "flexarm", ignore=shutil.ignore_patterns("__pycache__")
    )
    env = {k: v for k, v in os.environ.items() if k not in ("NUMBA_CACHE_DIR", "PYTHONPATH")}
    env["PYTHONPATH"] = str(site)

    def run() -> float:
        out = subprocess.run(
            [sys.executable, "-c", E2E, str(site)], env=env, capture_output=True, text=True, timeout=600
        )
        assert out.returncode == 0, out.stderr
        return float(out.stdout)

    before = run()
    kernels = site / "flexarm" / "_kernels.py"
    text = kernels.read_text()
    line = "        f[r] += tau[r] + d.joint_preload[r]\n"  # no preload here: the torque alone
    assert text.count(line) == 1
    kernels.write_text(text.replace(line, "        f[r] += 2.0 * tau[r] + d.joint_preload[r]\n"))
    assert list((site / "flexarm" / "__pycache__").glob("_simkernel.run_loop-*.nbi"))  # it was cached
    # a small displacement from rest, linear in the torque to 1e-10 (measured): the stale loop gives 1x
    assert run() == pytest.approx(2.0 * before, rel=1e-6)
