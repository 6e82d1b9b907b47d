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
