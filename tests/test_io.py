"""Atomic writes (flexarm._io): a failed or interrupted write keeps the earlier file whole and leaves no
temporary file; concurrent writes to one path never mix and never fail."""

from __future__ import annotations

import csv
import errno
import os
import subprocess
import sys
import threading
from pathlib import Path

import pytest

from flexarm._io import atomic, writable_dir, write_csv, write_text

FIELDS = ["case", "rmse_deg"]
EARLIER = [{"case": "SFC", "rmse_deg": 1.25}, {"case": "SFC+SMO", "rmse_deg": 0.5}]


def _interruptions():
    return [
        pytest.param(lambda: OSError(errno.ENOSPC, os.strerror(errno.ENOSPC)), id="disk-full"),
        pytest.param(KeyboardInterrupt, id="ctrl-c"),
        pytest.param(lambda: SystemExit(1), id="exit"),
    ]


@pytest.fixture
def earlier(tmp_path):
    p = write_csv(tmp_path / "table3.csv", EARLIER, FIELDS)
    return p, p.read_bytes()


@pytest.mark.parametrize("make_exc", _interruptions())
def test_a_csv_write_failing_part_way_keeps_the_earlier_file_and_leaves_no_temporary(
    earlier, monkeypatch, make_exc
):
    p, before = earlier
    real = csv.DictWriter.writerow
    written = []

    def fail_on_second_row(self, row):
        if written:
            raise make_exc()
        written.append(row)
        return real(self, row)

    monkeypatch.setattr(csv.DictWriter, "writerow", fail_on_second_row)
    exc_type = type(make_exc())
    with pytest.raises(exc_type):
        write_csv(p, [{"case": "A", "rmse_deg": 9.0}, {"case": "B", "rmse_deg": 8.0}], FIELDS)
    assert written  # the failure came after part of the new file was written
    assert p.read_bytes() == before
    assert [q.name for q in p.parent.iterdir()] == [p.name]


@pytest.mark.parametrize("make_exc", _interruptions())
def test_a_text_write_failing_part_way_keeps_the_earlier_file_and_leaves_no_temporary(
    earlier, monkeypatch, make_exc
):
    p, before = earlier
    real = Path.write_text
    targets = []

    def half_then_fail(self, text, *args, **kwargs):
        targets.append(self)
        real(self, text[: len(text) // 2], *args, **kwargs)
        raise make_exc()

    monkeypatch.setattr(Path, "write_text", half_then_fail)
    with pytest.raises(type(make_exc())):
        write_text(p, "x" * 10_000)
    monkeypatch.undo()
    # the half-written file was a temporary beside p, never p itself
    assert len(targets) == 1 and targets[0].parent == p.parent and targets[0] != p
    assert p.read_bytes() == before
    assert [q.name for q in p.parent.iterdir()] == [p.name]


def test_temporary_names_are_unique_beside_the_target_and_keep_its_extension(tmp_path):
    p = tmp_path / "fig3.png"
    with atomic(p) as a, atomic(p) as b:
        assert a != b
        assert a.parent == b.parent == tmp_path
        assert a.suffix == b.suffix == ".png"  # matplotlib and scipy.io.savemat go by the extension
        a.write_text("a")
        b.write_text("b")
    assert p.read_text() == "a"  # a was moved into place last (its context exited last)
    assert [q.name for q in tmp_path.iterdir()] == ["fig3.png"]


def test_a_new_file_gets_the_default_mode_not_a_private_one(tmp_path):
    old = os.umask(0o022)
    try:
        p = write_text(tmp_path / "summary.json", "{}")
    finally:
        os.umask(old)
    assert p.stat().st_mode & 0o777 == 0o644  # as open() would give: 0o666 less the umask


def _contents(n_writers: int) -> list[bytes]:
    # large enough that a write takes many system calls: a mixed file would show
    return [(f"writer {i}\n" * 20_000).encode() for i in range(n_writers)]


def test_threads_writing_one_path_never_mix_and_never_fail(tmp_path):
    p = tmp_path / "SFC.csv"
    contents = _contents(2)
    write_text(p, contents[0].decode())
    errors: list[BaseException] = []
    reads = {"whole": 0, "mixed": 0}
    done = threading.Event()

    def writer(text: str) -> None:
        try:
            for _ in range(150):
                write_text(p, text)
        except BaseException as exc:
            errors.append(exc)

    def reader() -> None:
        try:
            while not done.is_set():
                reads["whole" if p.read_bytes() in contents else "mixed"] += 1
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=writer, args=(c.decode(),)) for c in contents]
    watcher = threading.Thread(target=reader)
    watcher.start()
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    done.set()
    watcher.join()
    assert errors == []
    assert reads["mixed"] == 0 and reads["whole"] > 0  # every read saw one writer's file, whole
    assert p.read_bytes() in contents
    assert [q.name for q in tmp_path.iterdir()] == ["SFC.csv"]


@pytest.mark.slow
def test_processes_writing_one_path_never_mix_and_never_fail(tmp_path):
    # two runs into one --out: separate interpreters, as two `flexarm reproduce` would be
    p = tmp_path / "table3.csv"
    contents = _contents(2)
    code = (
        "import sys\n"
        "from flexarm._io import write_text\n"
        "text = sys.stdin.read()\n"
        "for _ in range(100):\n"
        "    write_text(sys.argv[1], text)\n"
    )
    procs = [
        subprocess.Popen(
            [sys.executable, "-c", code, str(p)],
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
        )
        for _ in contents
    ]
    for proc, c in zip(procs, contents):
        proc.stdin.write(c)
        proc.stdin.close()
    reads = {"whole": 0, "mixed": 0}
    while any(proc.poll() is None for proc in procs):
        if p.exists():  # once there, always there: os.replace never leaves the name empty
            reads["whole" if p.read_bytes() in contents else "mixed"] += 1
    results = [(proc.wait(), proc.stderr.read().decode()) for proc in procs]
    for proc in procs:
        proc.stdout.close()
        proc.stderr.close()
    assert results == [(0, "")] * len(procs)
    assert reads["mixed"] == 0
    assert p.read_bytes() in contents
    assert [q.name for q in tmp_path.iterdir()] == ["table3.csv"]


def test_concurrent_checks_of_one_out_directory_all_pass(tmp_path):
    errors: list[BaseException] = []

    def check() -> None:
        try:
            for _ in range(300):
                writable_dir(tmp_path / "results")
        except BaseException as exc:
            errors.append(exc)

    threads = [threading.Thread(target=check) for _ in range(3)]
    for t in threads:
        t.start()
    for t in threads:
        t.join()
    assert errors == []
    assert list((tmp_path / "results").iterdir()) == []  # no probe file left
