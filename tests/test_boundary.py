"""The command line's error boundary and whole-folder outputs: every way a command ends, one line.

Facts checked: each failure maps to its documented exit status and one line on
stderr; a bug's traceback goes to a log file, not the terminal; SIGTERM and
Ctrl-C unwind like an exception (clean-up runs); a closed stdout pipe ends
quietly; an output folder is the earlier run's or the new one's, whole, after a
failure part-way, an interrupt, a signal or two runs at once.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

import pytest

from flexarm._boundary import Terminated, run_command, terminate_as_interrupt
from flexarm._outdir import MANIFEST, output_dir
from flexarm.errors import ConfigError, SimulationError
from processes import default_sigint


def _raiser(exc: BaseException):
    def fn() -> int:
        raise exc

    return fn


def _one_line(capsys) -> str:
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and err.endswith("\n"), err
    return err.rstrip("\n")


@pytest.mark.parametrize(
    "exc, status, line",
    [
        (ConfigError("--fps inf: must be finite"), 2, "flexarm dummy: error: --fps inf: must be finite"),
        (SimulationError("diverged at t = 1.5 s"), 1, "flexarm dummy: failed: diverged at t = 1.5 s"),
        (
            OSError(errno.ENOSPC, "No space left on device", "out/a.csv"),
            1,
            "flexarm dummy: failed: out/a.csv: disk full (No space left on device)",
        ),
        (
            OSError(errno.EDQUOT, "Disk quota exceeded", "out/a.csv"),
            1,
            "flexarm dummy: failed: out/a.csv: disk full: quota exceeded (Disk quota exceeded)",
        ),
        (
            OSError(errno.EFBIG, "File too large", "out/a.mat"),
            1,
            "flexarm dummy: failed: out/a.mat: disk full: file too large for its file system "
            "(File too large)",
        ),
        (
            FileNotFoundError(errno.ENOENT, "No such file or directory", "a.toml"),
            2,
            "flexarm dummy: error: a.toml: No such file or directory",
        ),
        (
            PermissionError(errno.EACCES, "Permission denied", "/etc/x"),
            2,
            "flexarm dummy: error: /etc/x: Permission denied",
        ),
        (
            IsADirectoryError(errno.EISDIR, "Is a directory", "data"),
            2,
            "flexarm dummy: error: data: Is a directory",
        ),
        (
            OSError(errno.EIO, "Input/output error", "rec.csv"),
            1,
            "flexarm dummy: failed: rec.csv: Input/output error",
        ),
        (
            OSError("Timed out trying to connect to tcp://h:8786"),
            1,
            "flexarm dummy: failed: Timed out trying to connect to tcp://h:8786",
        ),
        (MemoryError(), 1, "flexarm dummy: failed: out of memory; run fewer columns"),
        (KeyboardInterrupt(), 130, "flexarm dummy: interrupted; nothing half-written was left"),
        (
            Terminated(signal.SIGTERM),
            143,
            "flexarm dummy: terminated (SIGTERM); nothing half-written was left",
        ),
        (Terminated(signal.SIGHUP), 129, "flexarm dummy: terminated (SIGHUP); nothing half-written was left"),
    ],
    ids=lambda v: type(v).__name__ if isinstance(v, BaseException) else None,
)
def test_each_failure_is_one_line_and_its_status(capsys, exc, status, line):
    assert run_command("flexarm dummy", _raiser(exc), memory_hint="run fewer columns") == status
    assert _one_line(capsys) == line


def test_a_returned_status_passes_through_without_a_line(capsys):
    assert run_command("flexarm dummy", lambda: 0) == 0
    assert run_command("flexarm dummy", lambda: 3) == 3
    assert capsys.readouterr().err == ""


def test_a_bug_is_one_line_and_its_traceback_goes_to_a_log(tmp_path, monkeypatch, capsys):
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path / "state"))

    def buggy_step() -> int:
        return {"a": 1}["b"]

    assert run_command("flexarm dummy", buggy_step, argv=["dummy", "x.toml"]) == 1
    line = _one_line(capsys)
    head, _, path = line.partition("; this is a bug: the traceback is in ")
    assert head == "flexarm dummy: internal error (KeyError: 'b')"
    log = Path(path)
    assert log.parent == tmp_path / "state" / "flexarm"
    text = log.read_text()
    assert "Traceback (most recent call last)" in text and "buggy_step" in text and "dummy x.toml" in text
    assert "Traceback" not in line


def test_a_bug_log_falls_back_to_the_temporary_folder(tmp_path, monkeypatch, capsys):
    blocker = tmp_path / "not-a-folder"
    blocker.write_text("")
    monkeypatch.setenv("XDG_STATE_HOME", str(blocker))  # flexarm/ cannot be made under a file
    monkeypatch.setattr("tempfile.tempdir", str(tmp_path / "tmp"))
    (tmp_path / "tmp").mkdir()
    assert run_command("flexarm dummy", _raiser(TypeError("unsupported operand"))) == 1
    path = Path(_one_line(capsys).rpartition("the traceback is in ")[2])
    assert path.parent == tmp_path / "tmp" and path.name.startswith("flexarm-crash-")
    assert "TypeError: unsupported operand" in path.read_text()


def test_a_broken_pipe_that_is_not_stdout_is_a_failure_line(capsys):
    # stdout (pytest's capture) is fine, so this broken pipe is some connection's: said, status 1
    assert run_command("flexarm dummy", _raiser(BrokenPipeError(errno.EPIPE, "Broken pipe"))) == 1
    assert _one_line(capsys) == "flexarm dummy: failed: Broken pipe"


def test_sigterm_in_process_unwinds_through_finally_and_restores_the_handler(capsys):
    cleaned = []

    def long_command() -> int:
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)  # the handler raises here, in the main thread
            return 0
        finally:
            cleaned.append(True)

    before = signal.getsignal(signal.SIGTERM)
    assert run_command("flexarm dummy", long_command) == 143
    assert cleaned == [True]
    assert _one_line(capsys) == "flexarm dummy: terminated (SIGTERM); nothing half-written was left"
    assert signal.getsignal(signal.SIGTERM) is before


def test_a_command_that_says_its_own_interrupt_gets_the_signal_status(capsys):
    def sweep_like() -> int:  # catches Ctrl-C itself (stores what finished) and returns 130
        try:
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        except KeyboardInterrupt:
            print("flexarm dummy: interrupted; 3 of 9 cases stored", file=sys.stderr)
            return 130
        return 0

    assert run_command("flexarm dummy", sweep_like) == 143
    assert _one_line(capsys) == "flexarm dummy: interrupted; 3 of 9 cases stored"


def test_an_ignored_signal_stays_ignored():
    before = signal.signal(signal.SIGHUP, signal.SIG_IGN)  # as under nohup
    try:
        with terminate_as_interrupt():
            assert signal.getsignal(signal.SIGHUP) is signal.SIG_IGN
    finally:
        signal.signal(signal.SIGHUP, before)


# ---------------------------------------------------------------- output folders


def _write_run(folder: Path, names: list[str], token: str, pause: float = 0.0) -> None:
    for n in names:
        (folder / n).write_text(token)
        time.sleep(pause)


def _snapshot(folder: Path) -> dict[str, str]:
    return {p.name: p.read_text() for p in sorted(folder.iterdir())}


def _leftovers(parent: Path) -> list[str]:
    return sorted(p.name for p in parent.rglob("*") if ".tmp-" in p.name or ".old-" in p.name)


def _first_run(tmp_path: Path) -> tuple[Path, dict[str, str]]:
    out = tmp_path / "results"
    with output_dir(out, command="flexarm dummy") as d:
        _write_run(d, ["SFC.csv", "SFC+SMO.csv", "metrics.json"], "old")
    return out, _snapshot(out)


def test_a_new_folder_is_written_whole_with_a_manifest(tmp_path):
    out, snap = _first_run(tmp_path)
    assert set(snap) == {"SFC.csv", "SFC+SMO.csv", "metrics.json", MANIFEST}
    manifest = json.loads(snap[MANIFEST])
    assert manifest["files"] == ["SFC+SMO.csv", "SFC.csv", "metrics.json"]
    assert manifest["command"] == "flexarm dummy"
    assert _leftovers(tmp_path) == []


def test_a_folder_has_the_mode_a_new_folder_gets_and_keeps_a_mode_given_to_it(tmp_path):
    out = tmp_path / "results"
    (tmp_path / "probe").mkdir()
    with output_dir(out) as d:
        _write_run(d, ["SFC.csv"], "old")
    assert out.stat().st_mode == (tmp_path / "probe").stat().st_mode  # not mkdtemp's 0700
    out.chmod(0o2770)  # a folder shared with a group
    with output_dir(out) as d:
        _write_run(d, ["SFC.csv"], "new")
    assert out.stat().st_mode & 0o7777 == 0o2770


def test_a_rerun_replaces_the_folder_so_a_failed_columns_old_files_are_gone(tmp_path):
    out, _ = _first_run(tmp_path)
    with output_dir(out) as d:  # SFC+SMO diverged this time: no files for it
        _write_run(d, ["SFC.csv", "metrics.json"], "new")
    assert _snapshot(out).keys() == {"SFC.csv", "metrics.json", MANIFEST}
    assert (out / "SFC.csv").read_text() == "new"
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("how", ["disk full", "Ctrl-C", "SIGTERM"])
def test_a_run_that_fails_part_way_leaves_the_old_folder_whole_and_no_temp(tmp_path, capsys, how):
    out, before = _first_run(tmp_path)
    real_write = Path.write_text
    writes = []

    def failing_write(self, *args, **kwargs):
        writes.append(self.name)
        if len(writes) == 2:  # the second file, half-way through the run
            if how == "disk full":
                raise OSError(errno.ENOSPC, "No space left on device")  # as a file object's write()
            if how == "Ctrl-C":
                raise KeyboardInterrupt
            os.kill(os.getpid(), signal.SIGTERM)
            time.sleep(5)
        return real_write(self, *args, **kwargs)

    def command() -> int:
        with output_dir(out) as d:
            Path.write_text = failing_write
            try:
                _write_run(d, ["SFC.csv", "SFC+SMO.csv", "metrics.json"], "new")
            finally:
                Path.write_text = real_write
        return 0

    status = run_command("flexarm dummy", command)
    line = _one_line(capsys)
    expect = {
        "disk full": (1, f"flexarm dummy: failed: {out}: disk full (No space left on device)"),
        "Ctrl-C": (130, "flexarm dummy: interrupted; nothing half-written was left"),
        "SIGTERM": (143, "flexarm dummy: terminated (SIGTERM); nothing half-written was left"),
    }[how]
    assert (status, line) == expect
    assert _snapshot(out) == before
    assert _leftovers(tmp_path) == []


def test_staging_folders_left_by_killed_runs_are_removed_and_live_ones_kept(tmp_path):
    import socket

    out, before = _first_run(tmp_path)
    dead = subprocess.run([sys.executable, "-c", "import os; print(os.getpid())"], capture_output=True)
    owners = {"dead": int(dead.stdout), "alive": os.getpid()}  # the first has exited
    for who, pid in owners.items():
        d = tmp_path / f".results.tmp-{who}"
        d.mkdir()
        (d / "SFC.npz").write_text("half")
        (d / ".flexarm-staging-owner").write_text(json.dumps({"host": socket.gethostname(), "pid": pid}))
    (tmp_path / ".results.old-dead").mkdir()  # set aside by a run killed before it removed it
    with output_dir(out) as d:
        _write_run(d, ["SFC.csv"], "new")
    assert _leftovers(tmp_path) == [".results.tmp-alive"]
    assert _snapshot(out).keys() == {"SFC.csv", MANIFEST}


def test_a_folder_with_files_flexarm_did_not_write_is_refused_before_any_work(tmp_path, capsys):
    mine = tmp_path / "thesis"
    mine.mkdir()
    (mine / "chapter1.tex").write_text("precious")
    ran = []

    def command() -> int:
        with output_dir(mine):
            ran.append(True)
        return 0

    assert run_command("flexarm dummy", command) == 2
    line = _one_line(capsys)
    assert line.startswith(
        f"flexarm dummy: error: --out {mine}: holds files flexarm did not write (chapter1.tex)"
    )
    assert ran == [] and _snapshot(mine) == {"chapter1.tex": "precious"}
    assert _leftovers(tmp_path) == []


def test_a_users_file_added_to_a_results_folder_is_kept(tmp_path):
    out, _ = _first_run(tmp_path)
    (out / "notes.txt").write_text("mine")
    with output_dir(out) as d:
        _write_run(d, ["SFC.csv", "metrics.json"], "new")
    snap = _snapshot(out)
    assert snap.keys() == {"SFC.csv", "metrics.json", "notes.txt", MANIFEST}
    assert snap["notes.txt"] == "mine" and snap["SFC.csv"] == "new"
    assert json.loads(snap[MANIFEST])["files"] == ["SFC.csv", "metrics.json"]
    assert _leftovers(tmp_path) == []


@pytest.mark.parametrize("name", ["..", ".", "../outside.txt", ""])
def test_a_manifest_naming_anything_outside_its_folder_owns_nothing(tmp_path, name):
    out, _ = _first_run(tmp_path)
    (tmp_path / "outside.txt").write_text("mine")
    doc = json.loads((out / MANIFEST).read_text())
    (out / MANIFEST).write_text(json.dumps({**doc, "files": [*doc["files"], name]}))
    with pytest.raises(ConfigError, match="holds files flexarm did not write"):
        with output_dir(out):
            pass
    assert (tmp_path / "outside.txt").read_text() == "mine"
    assert _snapshot(out).keys() == {"SFC.csv", "SFC+SMO.csv", "metrics.json", MANIFEST}


def test_a_run_that_would_overwrite_a_users_file_is_refused_and_changes_nothing(tmp_path):
    out, _ = _first_run(tmp_path)
    (out / "report.html").write_text("mine")
    before = _snapshot(out)
    with pytest.raises(ConfigError, match="would overwrite report.html, which flexarm did not write"):
        with output_dir(out) as d:
            _write_run(d, ["SFC.csv", "report.html"], "new")
    assert _snapshot(out) == before
    assert _leftovers(tmp_path) == []


def test_the_working_directory_as_out_is_written_in_place(tmp_path, monkeypatch):
    here = tmp_path / "work"
    here.mkdir()
    monkeypatch.chdir(here)
    for token in ("old", "new"):
        with output_dir(".") as d:
            assert d.parent == here  # staged inside: the working directory is not renamed away
            _write_run(d, ["SFC.csv", "metrics.json"] if token == "old" else ["SFC.csv"], token)
    assert _snapshot(here).keys() == {"SFC.csv", MANIFEST}
    assert (here / "SFC.csv").read_text() == "new"
    assert Path.cwd() == here and _leftovers(tmp_path) == []


def test_a_symlinked_out_keeps_its_link_and_replaces_the_target(tmp_path):
    target = tmp_path / "big-disk" / "results"
    target.mkdir(parents=True)
    link = tmp_path / "results"
    link.symlink_to(target)
    for token in ("old", "new"):
        with output_dir(link) as d:
            _write_run(d, ["SFC.csv"], token)
    assert link.is_symlink() and (target / "SFC.csv").read_text() == "new"
    assert _leftovers(tmp_path) == []


def test_an_out_that_is_a_file_is_refused(tmp_path):
    f = tmp_path / "file"
    f.write_text("")
    with pytest.raises(ConfigError, match="cannot write there"):
        with output_dir(f):
            pass
    with pytest.raises(ConfigError, match="cannot write there"):
        with output_dir(f / "sub"):
            pass


_WRITER = textwrap.dedent(
    """
    import sys, time
    from pathlib import Path
    from flexarm._boundary import run_command
    from flexarm._outdir import output_dir

    out, token, pause = sys.argv[1], sys.argv[2], float(sys.argv[3])

    def command():
        with output_dir(out, command="writer " + token) as d:
            sys.stdout.write("started\\n"); sys.stdout.flush()
            for i in range(6):
                (Path(d) / f"part{i}.txt").write_text(token)
                time.sleep(pause)
        return 0

    sys.exit(run_command("flexarm writer", command))
    """
)


def _writer(out: Path, token: str, pause: float) -> subprocess.Popen:
    return subprocess.Popen(
        [sys.executable, "-c", _WRITER, str(out), token, str(pause)],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )


@pytest.mark.slow
def test_two_runs_at_once_into_one_folder_each_leave_it_whole(tmp_path):
    out = tmp_path / "results"
    procs = [_writer(out, token, 0.05) for token in ("A", "B", "C")]
    for p in procs:
        _, err = p.communicate(timeout=120)
        assert p.returncode == 0 and err == ""
    snap = _snapshot(out)
    manifest = json.loads(snap.pop(MANIFEST))
    assert snap.keys() == {f"part{i}.txt" for i in range(6)}
    assert len(set(snap.values())) == 1  # one run's files, never a mix
    assert manifest["command"] == "writer " + next(iter(snap.values()))
    assert _leftovers(tmp_path) == []


@pytest.mark.slow
def test_sigterm_to_a_long_command_exits_143_in_one_line_and_leaves_nothing_temporary(tmp_path):
    out = tmp_path / "results"
    with output_dir(out) as d:
        _write_run(d, [f"part{i}.txt" for i in range(6)], "old")
    before = _snapshot(out)
    script = _WRITER.replace(
        'sys.stdout.write("started',
        # a semaphore known to multiprocessing's resource tracker: a process that dies without
        # unwinding leaves it, and the tracker warns of a "leaked semaphore"
        "import multiprocessing; lock = multiprocessing.get_context('spawn').Lock(); "
        'sys.stdout.write("started',
    )
    p = subprocess.Popen(
        [sys.executable, "-c", script, str(out), "new", "10"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    assert p.stdout.readline() == "started\n"
    p.send_signal(signal.SIGTERM)
    _, err = p.communicate(timeout=60)
    assert p.returncode == 143
    assert err == "flexarm writer: terminated (SIGTERM); nothing half-written was left\n"
    assert _snapshot(out) == before
    assert _leftovers(tmp_path) == []


@pytest.mark.slow
def test_a_closed_stdout_pipe_ends_quietly_with_141():
    script = textwrap.dedent(
        """
        import sys
        from flexarm._boundary import run_command

        def command():
            for i in range(200000):
                print(f"line {i}")
            return 0

        sys.exit(run_command("flexarm dummy", command))
        """
    )
    p = subprocess.Popen(
        [sys.executable, "-c", script], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )
    assert p.stdout.readline() == "line 0\n"
    p.stdout.close()  # as `| head -1` does
    with p.stderr:
        err = p.stderr.read()
    assert p.wait(timeout=60) == 141
    assert err == ""


# ---------------------------------------------------------------- the command line

_FLEXARM = [sys.executable, "-c", "import sys; from flexarm.cli import main; sys.exit(main())"]
_DONE = "interrupted; nothing half-written was left"


@pytest.fixture(scope="module")
def scenario_file(tmp_path_factory) -> Path:
    """The paper's scenario, one period of a 0.5 Hz reference (2 s): a short run for the command-line
    tests, which check exit statuses, lines and folders, none of them the run's length."""
    from importlib import resources

    text = (resources.files("flexarm") / "data" / "scenarios" / "paper.toml").read_text()
    assert "\nperiods = 2 " in text and "frequency_hz = 0.1 " in text
    p = tmp_path_factory.mktemp("cli") / "a.toml"
    p.write_text(
        text.replace("\nperiods = 2 ", "\nperiods = 1 ", 1).replace(
            "frequency_hz = 0.1 ", "frequency_hz = 0.5 ", 1
        )
    )
    return p


def _wait_for_stderr_line(p: subprocess.Popen, start: str) -> list[str]:
    """Standard error's lines up to the first that starts with ``start`` (all of them, if none does)."""
    lines = []
    while line := p.stderr.readline():
        lines.append(line)
        if line.startswith(start):
            break
    return lines


def _interrupt(argv: list[str], after: str) -> tuple[int, list[str]]:
    """Run the command (SIGINT at its default, :func:`processes.default_sigint`), send SIGINT
    (Ctrl-C) once stderr shows a line starting with ``after``."""
    p = subprocess.Popen(
        [*_FLEXARM, *argv],
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
        text=True,
        preexec_fn=default_sigint,
    )
    lines = _wait_for_stderr_line(p, after)
    assert lines and lines[-1].startswith(after), lines
    p.send_signal(signal.SIGINT)
    with p.stderr:
        rest = p.stderr.readlines()
    return p.wait(timeout=120), lines + rest


@pytest.mark.slow
def test_ctrl_c_during_simulate_is_one_line_130_and_the_earlier_folder_stays(scenario_file, tmp_path):
    from flexarm.cli import main

    out = tmp_path / "run"
    assert main(["simulate", str(scenario_file), "--out", str(out), "--column", "SFC"]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    argv = ["simulate", str(scenario_file), "--out", str(out), "--column", "SFC", "--column", "SFC+SMO"]
    status, err = _interrupt(argv, "  SFC: ")  # the first column done, the second running
    assert status == 130
    assert err[-1] == f"flexarm simulate: {_DONE}\n" and not any("Traceback" in e for e in err)
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before
    assert _leftovers(tmp_path) == []


@pytest.mark.slow
def test_ctrl_c_during_reproduce_is_one_line_130_and_the_earlier_folder_stays(tmp_path):
    out = tmp_path / "results"
    with output_dir(out) as d:  # an earlier run's folder
        _write_run(d, ["table3.csv", "summary.json"], "earlier")
    before = _snapshot(out)
    status, err = _interrupt(["reproduce", "--out", str(out)], "  scenario 'paper'")
    assert err[0].endswith(f"-> {out}\n")  # the folder the user gave, not its staging folder
    assert status == 130
    assert err[-1] == f"flexarm reproduce: {_DONE}\n" and not any("Traceback" in e for e in err)
    assert _snapshot(out) == before
    assert _leftovers(tmp_path) == []


@pytest.mark.slow
def test_a_column_that_diverges_on_a_rerun_leaves_no_old_files_beside_the_new_metrics(
    scenario_file, tmp_path, capsys
):
    from flexarm.cli import main

    out = tmp_path / "run"
    both = ["--column", "SFC", "--column", "SFC+ESO"]
    assert main(["simulate", str(scenario_file), "--out", str(out), *both]) == 0
    assert (out / "SFC+ESO.npz").exists()
    # the same run with the ESO at 2000 rad/s: the SFC completes, the ESO column's compensation
    # destabilises the loop within 0.03 s (as in test_runs)
    short = tmp_path / "short.toml"
    text = scenario_file.read_text()
    assert "bandwidth = 30.0  # rad/s: beta" in text and "current_limit_a = inf" in text
    short.write_text(text.replace("bandwidth = 30.0  # rad/s: beta", "bandwidth = 2000.0  # rad/s: beta"))
    assert main(["simulate", str(short), "--out", str(out), *both]) == 0
    metrics = json.loads((out / "metrics.json").read_text())
    assert list(metrics["failed_columns"]) == ["SFC+ESO"]
    assert not any(p.name.startswith("SFC+ESO.") for p in out.iterdir())
    assert _leftovers(tmp_path) == []


@pytest.mark.slow
def test_two_simulate_runs_at_once_into_one_folder_leave_one_whole_run(scenario_file, tmp_path):
    out = tmp_path / "x"
    runs = {"SFC": None, "SFC+SMO": None}
    for c in runs:
        runs[c] = subprocess.Popen(
            [*_FLEXARM, "simulate", str(scenario_file), "--out", str(out), "--column", c],
            stdout=subprocess.DEVNULL,
            stderr=subprocess.PIPE,
            text=True,
        )
    for p in runs.values():
        _, err = p.communicate(timeout=300)
        assert p.returncode == 0, err
    names = {p.name for p in out.iterdir()}
    (winner,) = json.loads((out / "metrics.json").read_text())["columns"]
    (loser,) = set(runs) - {winner}
    assert {f"{winner}.csv", f"{winner}.mat", f"{winner}.npz", "report.html", MANIFEST} <= names
    assert not any(n.startswith(loser + ".") for n in names)  # never the other run's files beside
    assert sorted(json.loads((out / MANIFEST).read_text())["files"]) == sorted(names - {MANIFEST})
    assert _leftovers(tmp_path) == []


@pytest.mark.slow
def test_params_into_a_closed_pipe_ends_quietly():
    p = subprocess.Popen([*_FLEXARM, "params"], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    p.stdout.close()  # the reader is gone before flexarm writes (as `| head -1` after its line)
    with p.stderr:
        err = p.stderr.read()
    assert p.wait(timeout=120) == 141
    assert err == ""


def test_out_of_memory_in_a_command_says_what_to_reduce(scenario_file, tmp_path, monkeypatch, capsys):
    import flexarm.runs
    from flexarm.cli import main

    def too_big(*args, **kwargs):
        raise MemoryError

    monkeypatch.setattr(flexarm.runs, "simulate_scenario", too_big)
    assert main(["simulate", str(scenario_file), "--out", str(tmp_path / "o")]) == 1
    assert _one_line(capsys) == (
        "flexarm simulate: failed: out of memory; run fewer columns (--column), "
        "or a shorter scenario (periods) or a lower sample_rate_hz"
    )
    assert list(tmp_path.iterdir()) == []


def test_a_bug_in_a_command_is_one_line_and_a_log(tmp_path, monkeypatch, capsys):
    from flexarm.cli import main
    from flexarm.model import ArmModel

    def broken(self, theta):
        raise TypeError("unsupported operand type(s) for +: 'float' and 'str'")

    monkeypatch.setattr(ArmModel, "modal_analysis", broken)
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path))
    assert main(["modes"]) == 1
    line = _one_line(capsys)
    assert line.startswith("flexarm modes: internal error (TypeError: unsupported operand type(s) for +")
    log = Path(line.rpartition("the traceback is in ")[2])
    assert log.parent == tmp_path / "flexarm" and "in broken" in log.read_text()


@pytest.mark.parametrize(
    "argv, match",
    [
        (["identify", "--max-nfev", "0"], "--max-nfev 0: must be a whole number >= 1"),
        (["identify", "--max-nfev", "-5"], "--max-nfev -5: must be a whole number >= 1"),
        (["identify", "--restarts", "-1"], "--restarts -1: must be a whole number >= 0"),
        (["animate", "{tmp}/r.npz", "--out", "{tmp}/a.gif", "--fps", "inf"], "--fps inf: must be finite"),
        (["animate", "{tmp}/r.npz", "--out", "{tmp}/a.gif", "--speed", "nan"], "--speed nan: must be"),
        (["animate", "{tmp}/r.npz", "--out", "{tmp}/a.gif", "--magnify", "inf"], "--magnify inf: must be"),
        (["animate", "{tmp}", "--out", "{tmp}/a.gif"], "{tmp}: a folder, not a saved result"),
        (["validate", "--data", "{tmp}", "--out", "{tmp}/o"], "--data {tmp}: a folder, not a rig record"),
        (["identify", "--data", "{tmp}", "--out", "{tmp}/o"], "--data {tmp}: a folder, not a rig record"),
        (["sweep-report", "{tmp}/r.sqlite", "--out", "{tmp}/o", "--worst", "-1"], "--worst -1: must be >= 0"),
        (["sweep-report", "{tmp}", "--out", "{tmp}/o"], "{tmp}: a folder, not a results file"),
    ],
)
def test_bad_command_line_values_are_refused_in_one_line_before_any_work(
    tmp_path, monkeypatch, capsys, argv, match
):
    import flexarm.identify
    import flexarm.validate

    def never(*args, **kwargs):
        raise AssertionError("the work started before the arguments were checked")

    monkeypatch.setattr(flexarm.identify, "identify", never)
    monkeypatch.setattr(flexarm.validate, "replay", never)
    from flexarm.cli import main

    argv = [a.format(tmp=tmp_path) for a in argv]
    if "identify" in argv and "--out" not in argv:
        argv += ["--out", str(tmp_path / "o")]
    assert main(argv) == 2
    assert match.format(tmp=tmp_path) in _one_line(capsys)
    assert not (tmp_path / "o").exists() and _leftovers(tmp_path) == []


def test_a_command_refuses_an_out_folder_of_other_files_before_any_work(tmp_path, monkeypatch, capsys):
    import flexarm.validate

    def never(*args, **kwargs):
        raise AssertionError("the work started before --out was checked")

    monkeypatch.setattr(flexarm.validate, "replay", never)
    (tmp_path / "paper.tex").write_text("mine")
    from flexarm.cli import main

    assert main(["validate", "--out", str(tmp_path)]) == 2
    assert "holds files flexarm did not write (paper.tex)" in _one_line(capsys)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["paper.tex"]
