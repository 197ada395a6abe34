"""Fixtures for the viewer tests: a synthetic case-2 run and Monte Carlo folder (see viewer_synth)."""

from __future__ import annotations

from pathlib import Path

import pytest
from viewer_synth import write_montecarlo, write_run


@pytest.fixture(scope="session")
def run_dir(tmp_path_factory) -> Path:
    return write_run(tmp_path_factory.mktemp("run") / "case2")


@pytest.fixture(scope="session")
def mc_dir(tmp_path_factory) -> Path:
    return write_montecarlo(tmp_path_factory.mktemp("mc") / "campaign")


@pytest.fixture
def start_viewer():
    """Start viewers with ``start_viewer(outdir, **kw)``; every one is stopped after the test
    and its port is checked to be closed."""
    import socket

    from viewer.viser_app import serve

    apps = []

    def start(outdir, **kw):
        kw.setdefault("port", 0)
        app = serve(outdir, **kw)
        apps.append(app)
        return app

    yield start
    for app in apps:
        host, port = app.host, app.port
        app.stop()
        with socket.socket() as s:
            s.settimeout(1.0)
            assert s.connect_ex((host, port)) != 0, f"viewer still listening on {host}:{port}"
