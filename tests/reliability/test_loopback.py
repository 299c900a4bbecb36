"""Default sockets are on loopback only: nothing a companion or a sim opens by default can be
reached from another machine (psutil's view of the process's sockets, no flags given)."""

import re
import socket
import subprocess
import sys

import psutil
import pytest
from fake_autopilot import FakeAutopilot, run_companion, wait_until

pytestmark = [pytest.mark.e2e, pytest.mark.timeout(90)]

LOOPBACK = {"127.0.0.1", "::1"}


def exposed_sockets(pid: int) -> tuple[list, list]:
    """(listening TCP sockets, bound UDP sockets) of a process, as psutil connections."""
    conns = psutil.Process(pid).net_connections(kind="inet")
    tcp = [c for c in conns if c.type == socket.SOCK_STREAM and c.status == psutil.CONN_LISTEN]
    udp = [c for c in conns if c.type == socket.SOCK_DGRAM]
    return tcp, udp


def test_companion_default_zenoh_listens_on_loopback_only():
    ap = FakeAutopilot()
    # no --zenoh-* flags: the defaults (peer mode, multicast scouting off, loopback listener)
    with run_companion(ap, "--goal-enu", "10,0", zenoh="default") as comp:
        wait_until(lambda: "zenoh bus open" in comp.log() or not comp.alive(), 60,
                   "the companion's zenoh session")
        assert comp.alive(), comp.log()[-3000:]
        tcp, udp = exposed_sockets(comp.p.pid)
    assert tcp, "the zenoh peer should listen somewhere (on loopback)"
    for c in tcp + udp:
        assert c.laddr.ip in LOOPBACK, f"socket bound to {c.laddr} ({c})"


def _port_free(port: int) -> bool:
    for host in ("0.0.0.0", "127.0.0.1"):
        with socket.socket() as s:
            try:
                s.bind((host, port))
            except OSError:
                return False
    return True


def test_sim_default_tcp_server_is_on_loopback():
    if not _port_free(5760):
        pytest.skip("port 5760 (the sim's fixed default) is in use on this machine")
    p = subprocess.Popen([sys.executable, "-m", "sitl_mock", "--duration-s", "60"],
                         stdout=subprocess.PIPE, stderr=subprocess.DEVNULL, text=True)
    try:
        line = p.stdout.readline()
        assert re.match(r"ready tcp:127\.0\.0\.1:5760\b", line), line
        tcp, udp = wait_until(lambda: (e := exposed_sockets(p.pid))[0] and e, 10,
                              "the sim's listening socket")
    finally:
        p.terminate()
        try:
            p.wait(10)
        except subprocess.TimeoutExpired:
            p.kill()
            p.wait(5)
        p.stdout.close()
    assert [(c.laddr.ip, c.laddr.port) for c in tcp] == [("127.0.0.1", 5760)]
    assert [c.laddr for c in udp if c.laddr.ip not in LOOPBACK] == []
