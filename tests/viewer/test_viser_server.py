"""The viser viewer's server side: binding, busy ports, playback state, run choice, export."""

from __future__ import annotations

import os
import signal
import socket
import subprocess
import sys
import time

import numpy as np
import psutil
import pytest
from viewer_synth import WORST_RUN

from viewer.viser_app import export_viser


def _listen_addresses(port: int) -> set[str]:
    conns = psutil.Process().net_connections(kind="inet")
    return {c.laddr.ip for c in conns if c.status == psutil.CONN_LISTEN and c.laddr.port == port}


def _non_loopback_ipv4() -> str | None:
    for addrs in psutil.net_if_addrs().values():
        for a in addrs:
            if a.family == socket.AF_INET and not a.address.startswith("127."):
                return a.address
    return None


def test_binds_loopback_only_by_default(start_viewer, run_dir):
    app = start_viewer(run_dir)
    assert app.url == f"http://127.0.0.1:{app.port}/"
    assert _listen_addresses(app.port) == {"127.0.0.1"}
    ip = _non_loopback_ipv4()
    if ip is not None:
        with socket.socket() as s:
            s.settimeout(1.0)
            assert s.connect_ex((ip, app.port)) != 0
    with socket.create_connection(("127.0.0.1", app.port), timeout=2.0):
        pass


def test_busy_port_gives_the_real_port(start_viewer, run_dir):
    with socket.socket() as blocker:
        blocker.bind(("127.0.0.1", 0))
        blocker.listen()
        busy = blocker.getsockname()[1]
        app = start_viewer(run_dir, port=busy)
        assert app.port != busy and f":{app.port}/" in app.url


class ManualClock:
    """A wall clock that moves only when the test says so (playback without timing luck)."""

    def __init__(self) -> None:
        self.now = 0.0

    def __call__(self) -> float:
        return self.now


def _wait_for(predicate, timeout=30.0) -> None:
    """Wait for a condition another thread makes true (the bound is generous: on a loaded
    machine the playback thread may be late; the result does not depend on when)."""
    deadline = time.monotonic() + timeout
    while not predicate():
        assert time.monotonic() < deadline, "condition not reached"
        time.sleep(0.01)


def test_play_advances_time_and_moves_bodies(start_viewer, run_dir):
    clock = ManualClock()
    app = start_viewer(run_dir, clock=clock)
    assert app.time == 0.0 and not app.playing
    before = app.body_position("lander").copy()
    app.gui["speed"].value = "2x"
    app.play()
    clock.now += 0.3  # 0.3 s of wall time at 2x: 0.6 s of flight
    _wait_for(lambda: app.time > 0.0)
    app.pause()
    assert app.time == pytest.approx(0.6)
    assert app.gui["time"].value == pytest.approx(app.time)
    assert np.linalg.norm(app.body_position("lander") - before) > 0.1
    app.set_time(99.0)  # clamped
    assert app.time == pytest.approx(3.0)


def test_playback_advance_is_speed_times_wall_time(start_viewer, run_dir):
    app = start_viewer(run_dir, clock=ManualClock())  # the thread sees a frozen clock
    app.gui["speed"].value = "0.5x" if "0.5x" in app.gui["speed"].options else "1x"
    speed = float(app.gui["speed"].value.rstrip("x"))
    app.play()
    app.advance(1.0)
    assert app.time == pytest.approx(speed)
    app.pause()
    app.advance(1.0)  # paused: no motion
    assert app.time == pytest.approx(speed)


def test_playback_stops_at_the_end(start_viewer, run_dir):
    clock = ManualClock()
    app = start_viewer(run_dir, clock=clock)
    app.set_time(2.9)
    app.gui["speed"].value = "10x"
    app.play()
    clock.now += 0.5
    _wait_for(lambda: not app.playing)
    assert app.time == pytest.approx(3.0)


def test_montecarlo_starts_on_worst_run_and_switches(start_viewer, mc_dir):
    app = start_viewer(mc_dir)
    assert app.run_id == WORST_RUN
    app.set_time(1.0)
    p_worst = app.body_position("lander").copy()
    app.select_run(0)
    assert app.run_id == 0
    assert np.linalg.norm(app.body_position("lander") - p_worst) > 1.0
    app.gui["run"].value = app._run_label(3)  # as the dropdown does it
    assert app.run_id == 3
    app.select_run(4)  # failed, shorter run: time clamped to its end
    assert app.time == pytest.approx(1.0) and app.scene.time[-1] == pytest.approx(1.5)


def test_export_viser_writes_recording_and_client(tmp_path, run_dir):
    out = export_viser(run_dir, tmp_path / "play" / "case2.viser", fps=10)
    assert out.stat().st_size > 10_000
    assert (out.parent / "index.html").stat().st_size > 100_000


def _start_cli_view(args):
    exe = os.path.join(os.path.dirname(sys.executable), "posttraj")
    return subprocess.Popen(
        [exe, "view", *args], stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True
    )


def _read_until(proc, marker: str) -> str:
    """Lines of stdout up to the first containing ``marker`` (EOF ends it too)."""
    seen = []
    for line in proc.stdout:
        seen.append(line)
        if marker in line:
            break
    return "".join(seen)


def _stop(proc) -> None:
    if proc.poll() is None:
        proc.kill()
        proc.wait()


def test_cli_view_reports_busy_port_and_stops_on_ctrl_c(run_dir):
    with socket.socket() as blocker:
        blocker.bind(("127.0.0.1", 0))
        blocker.listen()
        busy = blocker.getsockname()[1]
        with _start_cli_view([str(run_dir), "--port", str(busy)]) as proc:
            try:
                line = _read_until(proc, "posttraj viewer:")
                assert "posttraj viewer: http://127.0.0.1:" in line
                port = int(line.split("127.0.0.1:")[1].split("/")[0])
                assert port != busy
                with socket.create_connection(("127.0.0.1", port), timeout=2.0):
                    pass
                proc.send_signal(signal.SIGINT)
                assert proc.wait(timeout=60) == 0
                err = proc.stderr.read()
                assert f"port {busy} is busy; using {port}" in err
                assert "Aborted" not in err and "Traceback" not in err
            finally:
                _stop(proc)


@pytest.mark.parametrize("when", ["before_serving", "at_start_up_line", "twice"])
def test_cli_view_ctrl_c_at_any_moment_exits_0(run_dir, when):
    """The race of issue 8: SIGINT while the server starts, right after the start-up line,
    or twice in a row (a second Ctrl-C during shutdown) always exits 0 without 'Aborted!'."""
    with _start_cli_view([str(run_dir), "--port", "0"]) as proc:
        try:
            if when == "before_serving":
                # the command announces itself once its handler is installed, then loads
                # the folder and starts the server: the signal lands during start-up
                assert "loading" in proc.stderr.readline()
                proc.send_signal(signal.SIGINT)
            else:
                _read_until(proc, "posttraj viewer:")
                proc.send_signal(signal.SIGINT)
                if when == "twice":
                    proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=60) == 0
            err = proc.stderr.read()
            assert "Aborted" not in err and "Traceback" not in err, err
        finally:
            _stop(proc)


def test_port_probe_logs_one_line_not_a_traceback(run_dir):
    with _start_cli_view([str(run_dir), "--port", "0"]) as proc:
        try:
            line = _read_until(proc, "posttraj viewer:")
            port = int(line.split("127.0.0.1:")[1].split("/")[0])
            with socket.create_connection(("127.0.0.1", port), timeout=2.0):
                pass  # connect and close: no HTTP request, no handshake
            with socket.create_connection(("127.0.0.1", port), timeout=30.0) as s:
                s.sendall(b"GET / HTTP/1.1\r\nHost: 127.0.0.1\r\n\r\n")
                # read the whole response, up to the server's close: closing with unread
                # bytes would reset the connection while the server still writes the page,
                # and that reset is a second (legitimate) one-line log, not this probe's
                reply = b""
                while chunk := s.recv(65536):
                    reply += chunk
                assert reply.startswith(b"HTTP/1.1 200")
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=60) == 0
            err = proc.stderr.read()
            assert "Traceback" not in err
            probe = [ln for ln in err.splitlines() if "websocket handshake" in ln]
            assert len(probe) == 1, err
        finally:
            _stop(proc)


def test_cross_origin_websocket_is_refused(start_viewer, run_dir):
    from websockets.exceptions import InvalidStatus
    from websockets.sync.client import connect

    app = start_viewer(run_dir)
    url = f"ws://127.0.0.1:{app.port}/"
    proto = ["viser-v" + __import__("viser").__version__]
    with pytest.raises(InvalidStatus) as info:
        connect(url, origin="http://evil.example", subprotocols=proto, open_timeout=10).close()
    assert info.value.response.status_code == 403
    with connect(
        url, origin=f"http://127.0.0.1:{app.port}", subprotocols=proto, open_timeout=10
    ) as ws:
        assert ws.subprotocol is not None  # the viewer's own page is served


def test_same_origin_rule():
    from viewer.viser_app import same_origin

    assert same_origin(None, "127.0.0.1:8080")  # not a browser page
    assert same_origin("http://127.0.0.1:8080", "127.0.0.1:8080")
    assert same_origin("http://LOCALHOST:8080", "localhost:8080")
    assert not same_origin("http://127.0.0.1:9999", "127.0.0.1:8080")
    assert not same_origin("https://evil.example", "127.0.0.1:8080")
    assert not same_origin("http://127.0.0.1:8080", None)


def test_unbindable_host_fails_fast(run_dir):
    # 192.0.2.1 (TEST-NET-1, RFC 5737) is never an address of this machine; binding is
    # refused locally, no packet is sent
    with _start_cli_view([str(run_dir), "--host", "192.0.2.1", "--port", "0"]) as proc:
        try:
            assert proc.wait(timeout=60) == 1
            err = proc.stderr.read()
            assert "not an address of this machine" in err and "Traceback" not in err
        finally:
            _stop(proc)


def test_all_interfaces_warns(run_dir):
    with _start_cli_view([str(run_dir), "--host", "0.0.0.0", "--port", "0"]) as proc:
        try:
            out = _read_until(proc, "(Ctrl-C to stop)")
            proc.send_signal(signal.SIGINT)
            assert proc.wait(timeout=60) == 0
            err = proc.stderr.read()
            assert "binds every network interface" in err
            assert "(network)" in out
        finally:
            _stop(proc)
