"""The fault catalogue: every case in tests/fault_cases.py, through the real command line.

A case passes when the command exits with status 2 and prints exactly one line, starting
``error:`` and holding the case's words (the file, the field or option), with no traceback on
either stream, within a time and a memory bound, and when nothing in the case's folder nor in
the shared bench run it reads was written, changed or removed. Most cases run in this process
(``deckmark.cli.main``); the ones that once hung or ate memory run as child processes whose
peak memory is measured by the kernel (``wait4``).
"""

from __future__ import annotations

import faulthandler
import hashlib
import os
import resource
import signal
import socket
import subprocess
import sys
import threading
import time
from collections import Counter
from pathlib import Path

import pytest

from deckmark.cli import main

from fault_cases import CASES, ROOT, TINY

IN_PROCESS_LIMIT_S = 20.0     # the slowest honest answer is a refused or silent port, about 3 s
PROCESS_LIMIT_S = 60.0
PEAK_RSS_BYTES = 2 * 2**30     # a child's whole peak; the blow-ups reached tens of GB
SELF_RSS_BYTES = 4 * 2**30     # this process's peak after each in-process case


class _Hang(BaseException):
    """Raised into a case that ran past its time (a BaseException: no handler swallows it)."""


def _snapshot(folder: Path) -> dict[str, str]:
    out = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        out[rel] = "dir" if p.is_dir() else hashlib.sha256(p.read_bytes()).hexdigest()
    return out


class _SilentServer:
    """A TCP server on 127.0.0.1 that accepts connections and never says a word: not a scheduler."""

    def __init__(self):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(16)
        self.port = self.sock.getsockname()[1]
        self.held: list[socket.socket] = []
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        while True:
            try:
                conn, _ = self.sock.accept()
            except OSError:
                return
            self.held.append(conn)

    def close(self):
        self.sock.close()
        for c in self.held:
            c.close()


def _refused_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()  # nobody listens there now: a connection is refused
    return port


@pytest.fixture(scope="module")
def shared(tmp_path_factory):
    """A small finished bench run (real renders, Parquet, EXR, PNG), a read-only filesystem where
    the machine allows one, a refused port and a server that is not a scheduler."""
    base = tmp_path_factory.mktemp("catalogue")
    run = base / "run"
    subprocess.run([sys.executable, "-m", "deckmark", "bench", str(TINY), "-o", str(run), "--frames", "2",
                    "--negatives", "1", "--spp", "1", "--no-progress"], cwd=ROOT, check=True, capture_output=True,
                   timeout=300)
    ro = base / "ro"
    ro.mkdir()
    mounted = subprocess.run(["mount", "-t", "tmpfs", "-o", "ro,size=1m", "tmpfs", str(ro)],
                             capture_output=True).returncode == 0
    silent = _SilentServer()
    ns = {"run": run, "png": sorted((run / "frames").glob("*.png"))[0], "ro": ro if mounted else None,
          "refused": _refused_port(), "silent": silent.port}
    ns["snapshot"] = _snapshot(run)
    yield ns
    silent.close()
    if mounted:
        subprocess.run(["umount", str(ro)], check=False)


def _fill(text: str, subs: dict[str, str]) -> str:
    for key, value in subs.items():
        text = text.replace(key, value)
    return text


def _run_in_process(argv: list[str], capfd) -> tuple[int, str, str, float]:
    def expire(signum, frame):
        raise _Hang()

    capfd.readouterr()
    # a hang inside native code does not see the alarm: past a margin the whole run stops with
    # every thread's stack printed, rather than leaving CI waiting
    faulthandler.dump_traceback_later(IN_PROCESS_LIMIT_S + 40, exit=True)
    previous = signal.signal(signal.SIGALRM, expire)
    signal.setitimer(signal.ITIMER_REAL, IN_PROCESS_LIMIT_S)
    t0 = time.monotonic()
    try:
        rc = main(argv)
    except _Hang:
        rc = None
    finally:
        signal.setitimer(signal.ITIMER_REAL, 0)
        signal.signal(signal.SIGALRM, previous)
        faulthandler.cancel_dump_traceback_later()
    elapsed = time.monotonic() - t0
    out, err = capfd.readouterr()
    assert rc is not None, f"still running after {IN_PROCESS_LIMIT_S:.0f} s; stderr so far: {err[-2000:]}"
    return rc, out, err, elapsed


def _run_process(argv: list[str], cwd: Path, logs: Path) -> tuple[int, str, str, float, int]:
    out_path, err_path = logs / "stdout", logs / "stderr"
    t0 = time.monotonic()
    with open(out_path, "wb") as out, open(err_path, "wb") as err:
        proc = subprocess.Popen([sys.executable, "-m", "deckmark", *argv], cwd=cwd, stdout=out, stderr=err,
                                start_new_session=True)
    peak = 0
    while True:
        # the kernel's high-water mark of the child's own memory (VmHWM), read while it runs:
        # wait4's ru_maxrss would also count the test process it was forked from
        peak = max(peak, _vm_hwm_bytes(proc.pid))
        pid, status, usage = os.wait4(proc.pid, os.WNOHANG)
        if pid:
            break
        if time.monotonic() - t0 > PROCESS_LIMIT_S:
            os.killpg(proc.pid, signal.SIGKILL)
            os.wait4(proc.pid, 0)
            proc.returncode = -9
            pytest.fail(f"still running after {PROCESS_LIMIT_S:.0f} s")
        time.sleep(0.02)
    proc.returncode = os.waitstatus_to_exitcode(status)
    return (proc.returncode, out_path.read_text(errors="replace"), err_path.read_text(errors="replace"),
            time.monotonic() - t0, peak)


def _vm_hwm_bytes(pid: int) -> int:
    try:
        for line in Path(f"/proc/{pid}/status").read_text().splitlines():
            if line.startswith("VmHWM:"):
                return int(line.split()[1]) * 1024
    except (OSError, ValueError):
        pass
    return 0


@pytest.mark.parametrize("c", CASES, ids=[c.id for c in CASES])
def test_fault_gives_one_line_fast_within_memory_and_changes_nothing(c, shared, tmp_path, capfd, monkeypatch):
    if any("{ro}" in a for a in c.argv) and shared["ro"] is None:
        pytest.skip("no read-only filesystem: mounting a tmpfs needs root")
    d = tmp_path / "case"
    d.mkdir()
    subs = {"{d}": str(d), "{run}": str(shared["run"]), "{png}": str(shared["png"]), "{R}": str(ROOT),
            "{ro}": str(shared["ro"]), "{refused}": str(shared["refused"]), "{silent}": str(shared["silent"])}
    for name, content in c.files.items():
        if callable(content):
            content(d, shared["run"], name)
        else:
            data = content if isinstance(content, bytes) else _fill(content, subs).encode()
            (d / name).write_bytes(data)
    argv = [_fill(a, subs) for a in c.argv]
    before = _snapshot(d)
    monkeypatch.chdir(d)  # a default output folder (out/<name>) would land here, and be seen
    if c.process:
        rc, out, err, elapsed, peak = _run_process(argv, d, tmp_path)
        assert peak < PEAK_RSS_BYTES, f"peak memory {peak / 2**20:.0f} MiB"
        limit = PROCESS_LIMIT_S
    else:
        rc, out, err, elapsed = _run_in_process(argv, capfd)
        peak = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * 1024
        assert peak < SELF_RSS_BYTES, f"peak memory of the test process {peak / 2**20:.0f} MiB"
        limit = IN_PROCESS_LIMIT_S
    assert "Traceback" not in out + err, err[-3000:]
    lines = [line for line in err.splitlines() if line.strip()]
    assert rc == 2 and len(lines) == 1 and lines[0].startswith("error: "), (rc, err[-3000:])
    for word in c.words:
        assert _fill(word, subs) in lines[0], (word, lines[0])
    assert elapsed < limit
    assert _snapshot(d) == before, "the failed command wrote, changed or removed files"
    assert _snapshot(shared["run"]) == shared["snapshot"], "the shared run's files changed"


def _key(c) -> tuple:
    files = tuple(sorted((n, v if isinstance(v, (str, bytes)) else id(v)) for n, v in c.files.items()))
    return c.argv, files


def test_the_catalogue_holds_250_distinct_cases_over_every_command():
    ids = [c.id for c in CASES]
    assert len(ids) == len(set(ids)), [i for i, n in Counter(ids).items() if n > 1]
    # distinct inputs too, not one input under several names
    assert len({_key(c) for c in CASES}) == len(CASES) >= 250, len(CASES)
    assert {c.argv[0] for c in CASES} >= {"families", "markers", "render", "detect", "armcost", "bench",
                                          "falsepos", "report", "export"}
