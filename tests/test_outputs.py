"""Hardening, round two (issue 25, items 1-7 and the output paths of 12-13): no path loses a
finished result.

Each test stands for one class of the issue and fails on the code before it: the signal
during the swap (white-box: ``os.replace``/``os.rename`` patched to signal the process itself,
a real SIGINT or SIGTERM through the real handler), lookalike temporaries, concurrent writers
(a second process holding the claim), markers that are no markers, interrupted and killed long
runs (real signals to the console script), folders slipgait did not create.
"""

from __future__ import annotations

import errno
import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from slipgait import runtime
from slipgait.cli import main
from slipgait.errors import ConfigError
from slipgait.io import output
from slipgait.io.output import MARKER, atomic_directory, read_marker

SLIPGAIT = [sys.executable, "-m", "slipgait"]
QUICK = ["hop", "--no-solve", "--hops", "1", "--no-figures"]


def run_cli(args, cwd, **kw):
    return subprocess.run(
        SLIPGAIT + args, cwd=cwd, capture_output=True, text=True, timeout=600, **kw
    )


def _one_error_line(err: str, field: str = "--out") -> str:
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err, err
    assert lines[0].startswith(f"slipgait: error: {field}: "), err
    return lines[0]


def _make(dest: Path, text: str, **kw) -> None:
    with atomic_directory(dest, {"command": "test"}, **kw) as tmp:
        (tmp / "result").write_text(text)
        (tmp / "sub").mkdir()
        (tmp / "sub" / "more").write_text(text)


def _state(dest: Path) -> str:
    """'old' or 'new' for a complete output, anything else is a defect."""
    text = (dest / "result").read_text()
    assert (dest / "sub" / "more").read_text() == text
    assert read_marker(dest) is not None
    assert output.foreign_entries(dest, read_marker(dest)) == []
    return text


@pytest.fixture
def real_handler():
    """slipgait's SIGINT/SIGTERM handler for the test (pytest's own put back after)."""
    saved = {s: signal.getsignal(s) for s in (signal.SIGINT, signal.SIGTERM)}
    runtime._INTERRUPTED.clear()
    signal.signal(signal.SIGINT, runtime._on_signal)
    signal.signal(signal.SIGTERM, runtime._on_signal)
    yield
    for s, h in saved.items():
        signal.signal(s, h)
    runtime._INTERRUPTED.clear()
    output.release_output_directories()


# ------------------------------------------------------------ 1: a signal during the swap
@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
@pytest.mark.parametrize("which", [1, 2])
@pytest.mark.parametrize("when", ["before", "after"])
@pytest.mark.parametrize("place", ["swap", "fill"])
def test_a_signal_at_each_rename_leaves_old_intact_or_new_complete(
    tmp_path, monkeypatch, real_handler, signum, which, when, place
):
    """The signal is raised by the process itself just before or just after the first or
    second rename of the swap (``place='fill'``: of the moves into a folder slipgait did not
    create).  Before the fix the first rename's interrupt deleted both copies."""
    dest = tmp_path / "D"
    if place == "fill":
        dest.mkdir()  # a folder given by the user: filled in place, never renamed
    _make(dest, "old")
    inode = dest.stat().st_ino
    calls = []
    names = {"D", "result", "sub"}

    def signalling(real):
        def rename(a, b):
            if Path(a).name in names or Path(b).name in names:
                calls.append((a, b))
                if len(calls) == which and when == "before":
                    os.kill(os.getpid(), signum)
                real(a, b)
                if len(calls) == which and when == "after":
                    os.kill(os.getpid(), signum)
            else:
                real(a, b)

        return rename

    monkeypatch.setattr(output.os, "replace", signalling(os.replace))
    monkeypatch.setattr(output.os, "rename", signalling(os.rename))
    with pytest.raises(KeyboardInterrupt):
        _make(dest, "new")
    monkeypatch.undo()
    assert len(calls) >= which  # the signal was sent at the rename asked for
    assert _state(dest) in ("old", "new")
    assert _state(dest) == "new"  # signals wait for the swap: it completes
    if place == "fill":
        assert dest.stat().st_ino == inode
    output.recover_output_directory(dest)  # the next command's first step: nothing else left
    assert sorted(p.name for p in tmp_path.iterdir()) == ["D"]


def test_a_kill_amid_the_moves_of_a_fill_is_finished_by_the_next_command(tmp_path):
    """SIGKILL (no handler can run) after k of the moves into a folder slipgait did not
    create: the next claim finishes the moves, so D is the old or the new output, whole."""
    for k in range(1, 6):
        dest = tmp_path / f"case{k}" / "D"
        dest.mkdir(parents=True)
        _make(dest, "old")
        code = f"""
import os, sys
from pathlib import Path
from slipgait.io import output
real = os.rename
n = []
def rename(a, b):
    real(a, b)
    if Path(a).parent.name == "D" or Path(b).parent.name == "D":
        n.append(a)
        if len(n) == {k}:
            os._exit(9)
output.os.rename = rename
with output.atomic_directory(sys.argv[1]) as tmp:
    (tmp / "result").write_text("new")
    (tmp / "sub").mkdir()
    (tmp / "sub" / "more").write_text("new")
"""
        proc = subprocess.run([sys.executable, "-c", code, str(dest)])
        if proc.returncode == 0:  # fewer moves than k: the fill completed
            assert _state(dest) == "new"
            continue
        assert proc.returncode == 9
        output.claim_output_directory(dest)
        output.release_output_directories(dest)
        assert _state(dest) in ("old", "new")
        assert sorted(p.name for p in dest.parent.iterdir()) == ["D"]


# ------------------------------------------------------------ 2: lookalike temporaries
def test_folders_that_look_like_temporaries_are_never_touched(tmp_path, capsys):
    res = tmp_path / "res"
    assert main([*QUICK, "--out", str(res)]) == 0
    looks = {
        ".res.tmp-mine": "a user's folder",
        ".res.old-2024": "last year's results",
        ".res.tmp-999999999-abcdefgh": "the exact form, but no marker",
        ".res.old-999999999-abcdefgh": "the exact form, but no marker",
        "res.partial": "not slipgait's partial result",
    }
    for name, text in looks.items():
        (tmp_path / name).mkdir()
        (tmp_path / name / "data.txt").write_text(text)
    (tmp_path / ".res.tmp-999999999-abcdefgh" / ".complete").write_text("")
    os.rename(res, tmp_path / ".res.old-999999999-abcdefgh" / "res")  # a fake half swap
    capsys.readouterr()
    # report refuses (no DIR) and recovers nothing: neither folder is slipgait's
    assert main(["report", str(res)]) == 2
    _one_error_line(capsys.readouterr().err, "DIR")
    assert main([*QUICK, "--out", str(res)]) == 0
    for name, text in looks.items():
        assert (tmp_path / name / "data.txt").read_text() == text
    assert (tmp_path / ".res.old-999999999-abcdefgh" / "res" / "summary.json").is_file()
    assert main(["report", str(res)]) == 0


def test_files_named_like_a_killed_write_are_the_users(tmp_path, capsys):
    """Only mkstemp's exact form beside a listed file, a plain file, is a killed write's
    leftover; a user's ``.hops.csv.tmp-backup`` or a folder ``..slipgait-output.tmp-mydata``
    is foreign (the audit saw both deleted by the next run)."""
    out = tmp_path / "r1"
    assert main([*QUICK, "--out", str(out)]) == 0
    (out / ".summary.json.tmp-backup").write_text("precious")
    (out / "..slipgait-output.tmp-mydata").mkdir()
    (out / "..slipgait-output.tmp-mydata" / "thesis.tex").write_text("thesis")
    (out / ".summary.json.tmp-abcd1234").mkdir()  # the exact form, but a folder
    capsys.readouterr()
    assert main([*QUICK, "--out", str(out)]) == 2
    assert "entries slipgait did not write" in _one_error_line(capsys.readouterr().err)
    assert (out / ".summary.json.tmp-backup").read_text() == "precious"
    assert (out / "..slipgait-output.tmp-mydata" / "thesis.tex").read_text() == "thesis"
    for name in (".summary.json.tmp-backup", "..slipgait-output.tmp-mydata"):
        os.rename(out / name, tmp_path / name)
    (out / ".summary.json.tmp-abcd1234").rmdir()
    (out / ".summary.json.tmp-abcd1234").write_text("{")  # a killed write_json: slipgait's
    assert main([*QUICK, "--out", str(out)]) == 0


def test_a_resumed_fill_keeps_a_file_added_after_the_kill(tmp_path):
    """A kill amid the moves into a user's folder, then a file dropped into it: the next
    claim does not move that file out with the old output (the audit saw it deleted); the
    old output goes back and the new one is kept as D.partial."""
    dest = tmp_path / "ipx"
    dest.mkdir()
    _make(dest, "old")
    code = """
import os, sys
from pathlib import Path
from slipgait.io import output
real = os.rename
def rename(a, b):
    if Path(b).name == "result" and Path(b).parent.name == "ipx":
        os._exit(9)  # the old output moved out, nothing new in yet
    real(a, b)
output.os.rename = rename
with output.atomic_directory(sys.argv[1]) as tmp:
    (tmp / "result").write_text("new")
    (tmp / "sub").mkdir()
    (tmp / "sub" / "more").write_text("new")
"""
    assert subprocess.run([sys.executable, "-c", code, str(dest)]).returncode == 9
    (dest / "notes.txt").write_text("my notes")
    with pytest.raises(ConfigError):  # the user's file stops the replace, after the recovery
        output.claim_output_directory(dest)
    output.release_output_directories()
    assert (dest / "notes.txt").read_text() == "my notes"
    (dest / "notes.txt").unlink()
    assert _state(dest) == "old"
    assert (tmp_path / "ipx.partial" / "result").read_text() == "new"


def test_a_reused_process_id_does_not_stop_the_recovery(tmp_path):
    """A dead run's PID alive again (a container's PID 1, here this process's own): the
    temporaries are judged by their flock, so the half swap is still finished."""
    dest = tmp_path / "PR"
    _make(dest, "old")
    code = """
import os, sys
from slipgait.io import output
dest = sys.argv[1]
real = os.replace
def replace(a, b):
    real(a, b)
    if os.fspath(a) == dest:
        os._exit(9)
output.os.replace = replace
with output.atomic_directory(dest) as tmp:
    (tmp / "result").write_text("new")
    (tmp / "sub").mkdir()
    (tmp / "sub" / "more").write_text("new")
"""
    assert subprocess.run([sys.executable, "-c", code, str(dest)]).returncode == 9
    for p in tmp_path.iterdir():  # the dead run's PID becomes this (live) process's
        head, pid, rest = p.name.split("-", 2) if p.name.startswith(".PR.") else (None,) * 3
        if head is not None:
            os.rename(p, tmp_path / f"{head}-{os.getpid()}-{rest}")
    output.recover_output_directory(dest)
    assert _state(dest) == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["PR"]


# ------------------------------------------------------------ 3, 4: one writer at a time
_HOLD = """
import sys, time
from slipgait.io import output
output.claim_output_directory(sys.argv[1], replace=sys.argv[2] == "replace")
print("held", flush=True)
time.sleep(120)
"""


@pytest.fixture
def holder_process():
    procs = []

    def start(path: Path, mode: str):
        proc = subprocess.Popen(
            [sys.executable, "-c", _HOLD, str(path), mode], stdout=subprocess.PIPE, text=True
        )
        procs.append(proc)
        assert proc.stdout.readline().strip() == "held"
        return proc

    yield start
    for proc in procs:
        proc.kill()
        proc.wait()


@pytest.mark.parametrize("mode", ["in-place", "replace"])
@pytest.mark.parametrize(
    "command",
    [
        QUICK,
        ["gait", "sweep", "--parameter", "flight-time", "--from", "0.1", "--to", "0.11",
         "--steps", "2", "--workers", "1"],
        ["report"],
    ],
    ids=["hop", "sweep", "report"],
)  # fmt: skip
def test_a_second_writer_of_a_directory_is_refused(tmp_path, holder_process, mode, command):
    """Another command writes S (a sweep in place, a hop building its replacement): every
    writer, replacing or in place, gets exit 2 with one line and S is as it was."""
    s = tmp_path / "S"
    assert main([*QUICK, "--out", str(s)]) == 0
    before = {p.name: p.read_bytes() for p in s.iterdir() if p.is_file()}
    holder_process(s, mode)
    args = [*command, str(s)] if command == ["report"] else [*command, "--out", str(s)]
    proc = run_cli(args, cwd=tmp_path)
    assert proc.returncode == 2, proc.stderr
    field = "DIR" if command == ["report"] else "--out"
    assert "being written by another slipgait command" in _one_error_line(proc.stderr, field)
    assert {p.name: p.read_bytes() for p in s.iterdir() if p.is_file()} == before


def test_a_claim_on_a_missing_directory_is_refused_to_a_second_writer(tmp_path, holder_process):
    s = tmp_path / "new"
    holder_process(s, "replace")  # reserved: created, empty but for its marker, locked
    assert read_marker(s)["role"] == "reserved"
    proc = run_cli([*QUICK, "--out", str(s)], cwd=tmp_path)
    assert proc.returncode == 2
    assert "being written" in _one_error_line(proc.stderr)


def test_a_reserved_directory_that_got_nothing_is_removed(tmp_path):
    s = tmp_path / "o"
    assert main([*QUICK, "--out", str(s), "--set", "gait.hops=0"]) == 2  # refused after claim
    assert not s.exists()


# ------------------------------------------------------------ 5: the marker is no guard
@pytest.mark.parametrize("marker", ["empty-file", "directory", "other-json", "no-manifest"])
def test_a_lookalike_marker_makes_nothing_disposable(tmp_path, marker):
    out = tmp_path / "data"
    out.mkdir()
    (out / "thesis.tex").write_text("years of work")
    m = out / MARKER
    if marker == "empty-file":
        m.write_text("")
    elif marker == "directory":
        m.mkdir()
    elif marker == "other-json":
        m.write_text('{"written_by": "someone else", "manifest": ["thesis.tex"]}')
    else:  # an older slipgait's marker: what it lists is unknown
        m.write_text('{"written_by": "slipgait", "command": "hop"}')
    proc = run_cli([*QUICK, "--out", str(out)], cwd=tmp_path)
    assert proc.returncode == 2
    _one_error_line(proc.stderr)
    assert (out / "thesis.tex").read_text() == "years of work"


def test_a_foreign_file_in_a_slipgait_output_is_kept_and_refused(tmp_path, capsys):
    out = tmp_path / "hop"
    assert main([*QUICK, "--out", str(out)]) == 0
    (out / "figures_notes.md").write_text("mine")
    (out / "deep").mkdir()
    capsys.readouterr()
    assert main([*QUICK, "--out", str(out)]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "2 entries slipgait did not write" in line and "deep" in line
    assert (out / "figures_notes.md").read_text() == "mine"


def test_files_written_in_place_are_in_the_manifest(tmp_path):
    """A sweep writes in place; its files are listed, so a later run may replace the folder
    (and a file the user added there still stops it)."""
    out = tmp_path / "sw"
    args = ["gait", "sweep", "--parameter", "flight-time", "--from", "0.1", "--to", "0.11",
            "--steps", "2", "--workers", "1", "--out", str(out)]  # fmt: skip
    assert main(args) == 0
    record = read_marker(out)
    assert {"sweep.csv", "sweep.json", "sweep.png"} <= set(record["manifest"])
    assert output.foreign_entries(out, record) == []
    assert main(["report", str(out)]) == 0
    assert "report.html" in read_marker(out)["manifest"]
    assert output.foreign_entries(out, read_marker(out)) == []
    assert main([*QUICK, "--out", str(out)]) == 0  # replaced: every entry was slipgait's


# ------------------------------------------------------------ 6: interrupted long runs
def _tmp_rows(parent: Path, name: str) -> int:
    for p in parent.glob(f".{name}.tmp-*"):
        with open(p / "hops.csv", encoding="utf-8") as fh:
            return sum(1 for _ in fh) - 1
    return 0


def _start_long_run(tmp_path: Path, out: Path, rows: int = 25) -> subprocess.Popen:
    proc = subprocess.Popen(
        [*SLIPGAIT, "hop", "--stabilize", "--hops", "5000", "--no-figures", "--out", str(out)],
        cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
    )  # fmt: skip
    deadline = time.monotonic() + 300
    while time.monotonic() < deadline and proc.poll() is None:
        try:
            if _tmp_rows(tmp_path, out.name) >= rows:
                return proc
        except (OSError, StopIteration):
            pass
        time.sleep(0.05)
    proc.kill()
    raise AssertionError(f"the run never streamed {rows} hops: {proc.communicate()[1]}")


@pytest.mark.parametrize("signum", [signal.SIGINT, signal.SIGTERM])
def test_an_interrupted_long_run_keeps_its_finished_hops(tmp_path, signum, capsys):
    out = tmp_path / "long"
    proc = _start_long_run(tmp_path, out)
    proc.send_signal(signum)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130, err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and "Traceback" not in err
    rows = (out / "hops.csv").read_text().splitlines()
    k = len(rows) - 1
    assert k >= 25 and lines[0] == f"slipgait: interrupted (hops 0..{k - 1} written to {out})"
    summary = json.loads((out / "summary.json").read_text())
    assert summary["interrupted"] is True and summary["hops_completed"] == k
    assert [int(r.split(",")[0]) for r in rows[1:]] == list(range(k))  # whole rows, in order
    assert sorted(p.name for p in tmp_path.iterdir()) == ["long"]
    assert main(["report", str(out)]) == 0  # the kept folder is a result report reads


def test_an_interrupt_never_replaces_a_complete_output(tmp_path):
    """A Ctrl-C one hop into a rerun keeps the earlier complete output (issue 25, item 1) and
    its finished hops beside it (item 6), as the audit asked."""
    out = tmp_path / "long"
    assert main([*QUICK, "--out", str(out)]) == 0
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    proc = _start_long_run(tmp_path, out)
    proc.send_signal(signal.SIGINT)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode == 130
    partial = tmp_path / "long.partial"
    assert err.strip().endswith(f"written to {partial})") and len(err.strip().splitlines()) == 1
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert json.loads((partial / "summary.json").read_text())["interrupted"] is True
    assert read_marker(partial)["role"] == "partial"


def test_a_killed_long_run_is_kept_as_partial_by_the_next_run(tmp_path, capsys):
    out = tmp_path / "long"
    proc = _start_long_run(tmp_path, out)
    proc.kill()  # SIGKILL: nothing of slipgait's runs
    proc.wait(30)
    streamed = _tmp_rows(tmp_path, "long")
    assert streamed >= 25
    capsys.readouterr()
    assert main([*QUICK, "--out", str(out)]) == 0
    err = capsys.readouterr().err
    assert f"what it had written is kept in {tmp_path / 'long.partial'}" in err
    rows = (tmp_path / "long.partial" / "hops.csv").read_text().splitlines()
    assert len(rows) - 1 >= streamed
    assert read_marker(tmp_path / "long.partial")["role"] == "partial"
    assert (out / "summary.json").is_file()
    assert main([*QUICK, "--out", str(out)]) == 0  # kept, not deleted, by a later run
    assert (tmp_path / "long.partial" / "hops.csv").is_file()


# ------------------------------------------------------------ 7: folders slipgait did not create
def test_an_empty_foreign_directory_is_written_into_in_place(tmp_path):
    d = tmp_path / "shared"
    d.mkdir()
    os.chmod(d, 0o1777)  # /var/tmp-like: world-writable, sticky
    inode = d.stat().st_ino
    for _ in range(2):  # the second run replaces the first's files, in place too
        assert main([*QUICK, "--out", str(d)]) == 0
        assert d.stat().st_ino == inode and (d.stat().st_mode & 0o7777) == 0o1777
        record = read_marker(d)
        assert record["in_place"] is True and (d / "summary.json").is_file()
        assert output.foreign_entries(d, record) == []
    assert sorted(p.name for p in tmp_path.iterdir()) == ["shared"]


def test_a_mount_point_is_refused_to_a_replacing_writer(tmp_path, monkeypatch):
    """A folder on another device than its parent: the output, built beside it, cannot be
    renamed into it, so a replacing writer refuses it before the work (the audit found an
    EXDEV traceback); an in-place writer (a sweep, report) writes into it."""
    d = tmp_path / "mnt"
    assert main([*QUICK, "--out", str(d)]) == 0
    real_stat = os.stat

    def stat(path, *a, **kw):
        st = real_stat(path, *a, **kw)
        if Path(path) == d:
            return os.stat_result((*st[:2], st.st_dev + 1, *st[3:]))
        return st

    monkeypatch.setattr(output.os, "stat", stat)
    with pytest.raises(ConfigError, match="is a mount point: an output is built beside it"):
        output.check_output_directory(d)
    output.check_output_directory(d, replace=False)  # written into in place: fine


# ------------------------------------------------------------ 12, 13: output paths, disks
def test_a_full_disk_is_one_line_and_the_output_is_as_it_was(tmp_path, monkeypatch, capsys):
    out = tmp_path / "hop"
    assert main([*QUICK, "--out", str(out)]) == 0
    before = (out / "summary.json").read_bytes()
    from slipgait.io import results

    def full(*a, **kw):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(results, "write_csv", full)
    capsys.readouterr()
    assert main([*QUICK, "--out", str(out)]) == 2
    line = _one_error_line(capsys.readouterr().err)
    assert "No space left on device" in line
    assert line.endswith(f"{out} is as it was; what it had written is kept in {out}.partial")
    assert (out / "summary.json").read_bytes() == before
    assert sorted(p.name for p in tmp_path.iterdir()) == ["hop", "hop.partial"]
    assert (tmp_path / "hop.partial" / "hops.csv").is_file()  # the streamed hop is not lost


def test_report_on_a_read_only_file_system_is_one_line(tmp_path, monkeypatch, capsys):
    out = tmp_path / "hop"
    assert main([*QUICK, "--out", str(out)]) == 0
    before = (out / "report.html").read_bytes()
    real = output.tempfile.mkstemp

    def read_only(*a, **kw):
        if kw.get("dir") == out or (a and a[-1] == out):
            raise OSError(errno.EROFS, "Read-only file system")
        return real(*a, **kw)

    monkeypatch.setattr(output.tempfile, "mkstemp", read_only)
    capsys.readouterr()
    assert main(["report", str(out)]) == 2
    assert "Read-only file system" in _one_error_line(capsys.readouterr().err, "DIR")
    assert (out / "report.html").read_bytes() == before


@pytest.mark.parametrize(
    "out, reason",
    [
        (b"/tmp/caf\xe9-\xff", "is not valid UTF-8"),
        ("/proc/x", "cannot create /proc/x"),
        ("/".join(["q" * 200] * 19) + "/" + "r" * 190, "bytes long (at most 3900)"),
    ],
    ids=["non-utf8", "proc", "4kB"],
)
def test_bad_output_paths_are_refused_before_the_work(tmp_path, out, reason):
    """Found before the gait solve (the run's stdout stays empty and nothing is created),
    not at the swap after the whole run."""
    args = [os.fsencode(a) for a in [*SLIPGAIT, "hop", "--no-figures", "--out"]] + [
        os.fsencode(out)
    ]
    proc = subprocess.run(args, cwd=tmp_path, capture_output=True, timeout=600)
    err = proc.stderr.decode("utf-8", "replace")
    assert proc.returncode == 2, err
    assert reason in _one_error_line(err)
    assert proc.stdout == b"" and list(tmp_path.iterdir()) == []
