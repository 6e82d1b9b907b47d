"""The in-process cluster the bench starts listens on loopback only, with no dashboard."""

from __future__ import annotations

import ipaddress
import os

import psutil

from deckmark.bench.sweep import dask_client


def _listening() -> set[tuple[str, int]]:
    return {(c.laddr.ip, c.laddr.port) for c in psutil.Process(os.getpid()).net_connections(kind="inet")
            if c.status == psutil.CONN_LISTEN}


def test_local_cluster_serves_nothing_beyond_loopback():
    before = _listening()
    with dask_client(workers=1) as client:
        opened = _listening() - before
        services = client.scheduler_info().get("services", {})
    # the scheduler's and the worker's HTTP servers: both bound to 127.0.0.1
    assert opened, "expected the scheduler and worker HTTP servers to be listening"
    assert all(ipaddress.ip_address(ip).is_loopback for ip, _ in opened), opened
    assert 8787 not in {port for _, port in opened} and services.get("dashboard") != 8787


# -- a scheduler that is not there, not a scheduler, or has no worker: said fast and in words ----

import socket  # noqa: E402
import threading  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import pytest  # noqa: E402

from deckmark.bench import sweep  # noqa: E402
from deckmark.errors import DeckmarkError  # noqa: E402

TINY = Path(__file__).resolve().parents[1] / "scenarios" / "tiny-test.yaml"


@pytest.mark.parametrize("address", ["notanaddress", "http://127.0.0.1:8786", "tcp://127.0.0.1", "tcp://:8786",
                                     "tcp://127.0.0.1:99999", "tcp://127.0.0.1:86; rm -rf /"])
def test_bad_scheduler_addresses_are_refused_before_any_connection(address):
    with pytest.raises(DeckmarkError, match="expected a Dask scheduler address"):
        sweep.check_scheduler_address(address)
    assert sweep.check_scheduler_address("tcp://127.0.0.1:8786") == ("tcp", "127.0.0.1", 8786)


def _free_port() -> int:
    s = socket.socket()
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _refused(out: Path, address: str, words: str, within_s: float) -> None:
    t0 = time.monotonic()
    with pytest.raises(DeckmarkError, match=words):
        sweep.run_scenario(TINY, out, scheduler=address, progress=False)
    assert time.monotonic() - t0 < within_s
    assert not out.exists()


def test_a_refused_port_is_reported_within_three_seconds(tmp_path):
    _refused(tmp_path / "out", f"tcp://127.0.0.1:{_free_port()}", "cannot reach 127.0.0.1", 3.0 + 2.0)


def test_a_server_that_is_not_a_scheduler_is_reported(tmp_path, monkeypatch):
    monkeypatch.setattr(sweep, "SCHEDULER_HANDSHAKE_S", 2.0)
    server = socket.socket()
    server.bind(("127.0.0.1", 0))
    server.listen(4)
    held = []
    stop = threading.Event()

    def accept():  # accepts and says nothing, as a web or ssh server waiting for its client would
        server.settimeout(0.2)
        while not stop.is_set():
            try:
                held.append(server.accept()[0])
            except OSError:
                pass

    thread = threading.Thread(target=accept, daemon=True)
    thread.start()
    try:
        _refused(tmp_path / "out", f"tcp://127.0.0.1:{server.getsockname()[1]}",
                 "does not answer as a Dask scheduler", 2.0 + 10.0)
    finally:
        stop.set()
        thread.join()
        for conn in held:
            conn.close()
        server.close()


def test_a_scheduler_without_workers_is_reported(tmp_path, monkeypatch):
    from distributed import LocalCluster

    monkeypatch.setattr(sweep, "SCHEDULER_WORKERS_S", 2.0)
    with LocalCluster(n_workers=0, processes=False, protocol="tcp", host="127.0.0.1",
                      dashboard_address="127.0.0.1:0", scheduler_kwargs={"dashboard": False}) as cluster:
        _refused(tmp_path / "out", cluster.scheduler_address, "has no worker", 2.0 + 12.0)


def test_dask_log_goes_to_the_run_folder_not_the_terminal(tmp_path, capfd):
    import logging

    log = tmp_path / "run" / "dask.log"
    with sweep._dask_log(log):
        logging.getLogger("distributed.worker").error("Compute Failed: a task's traceback")
        # Dask's event loop (tornado) logs a callback's exception: once a signal landed inside a
        # blocking Dask call, a traceback of Dask's own reached the terminal beside our one line
        logging.getLogger("tornado.application").error("Exception in callback sync.<locals>.cancel")
    assert "Compute Failed" in log.read_text() and "Exception in callback" in log.read_text()
    err = capfd.readouterr().err
    assert "Compute Failed" not in err and "Exception in callback" not in err
    with sweep._dask_log(tmp_path / "quiet" / "dask.log"):
        pass
    assert not (tmp_path / "quiet").exists()  # nothing logged, nothing written
