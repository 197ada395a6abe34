"""Campaign integrity: resume verifies what it skips and reruns what is broken; damaged
sample files are recovered; replay says when a stored file is missing or damaged;
unusable --scheduler addresses give a clear error and exit 3 (loopback only)."""

from __future__ import annotations

import shutil
import socket
import subprocess
import threading
from pathlib import Path

import pyarrow.parquet as pq
import pytest
from mc_common import MC_DECK, POSTTRAJ, SHORT, same_table, sha

from posttraj.io.campaign import read_trajectory_table
from posttraj.montecarlo.campaign import run_campaign

N, SEED = 8, 11


@pytest.fixture(scope="module")
def ref(tmp_path_factory):
    out = tmp_path_factory.mktemp("integrity") / "ref"
    run_campaign(MC_DECK, N, SEED, out, workers=2, batch_size=3, overrides=SHORT, nominal=False)
    return out


def _copy(ref, tmp_path) -> Path:
    out = tmp_path / "c"
    shutil.copytree(ref, out)
    return out


def _part_of(out, run_id: int, kind: str = "trajectories") -> Path:
    for p in sorted((out / kind).glob("part-*.parquet")):
        if run_id in pq.read_table(p, columns=["run_id"])["run_id"].to_pylist():
            return p
    raise AssertionError(f"no {kind} part holds run {run_id}")


def _ids(path) -> list[int]:
    return sorted(set(pq.read_table(path, columns=["run_id"])["run_id"].to_pylist()))


def _resume(out):
    return run_campaign(
        MC_DECK, N, SEED, out, workers=2, batch_size=3, overrides=SHORT, nominal=False
    )


def _truncate(path: Path, frac: float = 0.5) -> None:
    data = path.read_bytes()
    path.write_bytes(data[: int(len(data) * frac)])


def test_resume_reruns_truncated_and_missing_trajectories(ref, tmp_path):
    out = _copy(ref, tmp_path)
    cut, gone = _part_of(out, 1), _part_of(out, 6)  # batches [0, 1, 2] and [6, 7]
    rerun = sorted(set(_ids(cut)) | set(_ids(gone)))
    _truncate(cut)
    gone.unlink()
    res = _resume(out)
    assert sorted(res.repaired) == rerun, res.repaired
    assert "missing" in res.repaired[6] and "unreadable" in res.repaired[1]
    assert res.ran == len(rerun) and res.skipped == N - len(rerun)
    assert sha(out / "samples.parquet") == sha(ref / "samples.parquet")
    for i in range(N):
        assert same_table(read_trajectory_table(out, i), read_trajectory_table(ref, i))
    assert _resume(out).ran == 0  # now intact


def test_resume_reruns_a_run_whose_trajectory_was_altered(ref, tmp_path):
    """A readable file with one changed value: the recorded sha256 catches it."""
    import pyarrow as pa
    import pyarrow.compute as pc

    out = _copy(ref, tmp_path)
    part = _part_of(out, 4)
    t = pq.read_table(part)
    col = t["lander.speed"]
    bumped = pc.if_else(
        pc.equal(t["run_id"], 4), pc.multiply(col, pa.scalar(1.0001, col.type)), col
    )
    pq.write_table(
        t.set_column(t.schema.get_field_index("lander.speed"), "lander.speed", bumped),
        part,
    )
    res = _resume(out)
    assert 4 in res.repaired and "does not match" in res.repaired[4]
    assert same_table(read_trajectory_table(out, 4), read_trajectory_table(ref, 4))
    assert sha(out / "samples.parquet") == sha(ref / "samples.parquet")


def test_damaged_part_and_samples_file_are_recovered(ref, tmp_path):
    out = _copy(ref, tmp_path)
    victim = _part_of(out, 3, "samples")
    lost = _ids(victim)
    victim.write_bytes(victim.read_bytes()[:100])  # cut short
    (out / "samples.parquet").write_bytes(b"")  # empty
    res = _resume(out)
    assert res.ran == len(lost) and res.skipped == N - len(lost)
    assert sha(out / "samples.parquet") == sha(ref / "samples.parquet")
    assert (out / "samples" / f"damaged-{victim.name}").exists()  # kept aside


def _replay(out, i):
    return subprocess.run(
        [POSTTRAJ, "replay", str(out), str(i)], capture_output=True, text=True, timeout=300
    )


def test_replay_reports_missing_and_damaged_files(ref, tmp_path):
    out = _copy(ref, tmp_path)
    cut, gone = _part_of(out, 2), _part_of(out, 4)  # runs 0-2, runs 3-5
    _truncate(cut, 0.3)
    gone.unlink()
    r = _replay(out, 2)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "identical" not in r.stdout and "no coarse trajectory of run 2" in r.stderr, r.stderr
    r = _replay(out, 4)
    assert r.returncode == 1 and "Traceback" not in r.stderr
    assert "identical" not in r.stdout and "no coarse trajectory of run 4" in r.stderr
    r = _replay(out, 7)
    assert r.returncode == 0 and "identical" in r.stdout, r.stderr


# ----------------------------------------------------------------------------- --scheduler
def _mc_scheduler(tmp_path, address, timeout="2"):
    cmd = [POSTTRAJ, "mc", str(MC_DECK), "-n", "2", "-o", str(tmp_path / "o"), "--no-report"]
    cmd += ["--scheduler", address, "--scheduler-timeout", timeout]
    cmd += [a for s in SHORT for a in ("--set", s)]
    return subprocess.run(cmd, capture_output=True, text=True, timeout=120)


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class _Listener:
    """A loopback TCP listener that is not dask: silent, or answering garbage bytes."""

    def __init__(self, reply: bytes = b""):
        self.sock = socket.socket()
        self.sock.bind(("127.0.0.1", 0))
        self.sock.listen(8)
        self.port = self.sock.getsockname()[1]
        self.reply = reply
        self.conns = []
        self.stop = threading.Event()
        self.thread = threading.Thread(target=self._serve, daemon=True)
        self.thread.start()

    def _serve(self):
        self.sock.settimeout(0.2)
        while not self.stop.is_set():
            try:
                conn, _ = self.sock.accept()
            except OSError:
                continue
            self.conns.append(conn)
            if self.reply:
                try:
                    conn.sendall(self.reply)
                except OSError:
                    pass

    def close(self):
        self.stop.set()
        self.thread.join(5)
        for c in self.conns:
            c.close()
        self.sock.close()


@pytest.mark.parametrize("address", ["garbage", "tcp://127.0.0.1:notaport", "udp://127.0.0.1:1"])
def test_scheduler_garbage_address(tmp_path, address):
    r = _mc_scheduler(tmp_path, address)
    assert r.returncode == 3 and "Traceback" not in r.stderr, r.stderr
    assert "not an address" in r.stderr or "unsupported scheme" in r.stderr


def test_scheduler_refused_port(tmp_path):
    r = _mc_scheduler(tmp_path, f"tcp://127.0.0.1:{_free_port()}")
    assert r.returncode == 3 and "Traceback" not in r.stderr, r.stderr
    assert "connection refused" in r.stderr


@pytest.mark.parametrize(
    "reply", [b"", b"HTTP/1.1 400 Bad Request\r\n\r\n" + b"\xff" * 64], ids=["silent", "garbage"]
)
def test_scheduler_not_dask(tmp_path, reply):
    lst = _Listener(reply)
    try:
        r = _mc_scheduler(tmp_path, f"tcp://127.0.0.1:{lst.port}")
    finally:
        lst.close()
    assert r.returncode == 3 and "Traceback" not in r.stderr, r.stderr
    assert "not a dask scheduler" in r.stderr


def test_scheduler_no_answer_is_a_timeout(monkeypatch):
    """An unreachable address (no SYN-ACK) is a TimeoutError from connect: stated as such.
    (No test may touch a non-loopback address, so the timeout is injected.)"""
    from posttraj.montecarlo import cluster

    def no_answer(addr, timeout):
        raise TimeoutError("timed out")

    monkeypatch.setattr(cluster.socket, "create_connection", no_answer)
    with pytest.raises(
        cluster.SchedulerError, match=r"no answer from 10\.255\.0\.1:8786 within 3 s"
    ):
        cluster.connect("tcp://10.255.0.1:8786", 3.0)
