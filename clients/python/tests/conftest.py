"""Fixtures: a real `rlgd run` (its simulated gyro) on an iceoryx2 prefix of
its own, and a watchdog for anything that can hang."""

import faulthandler
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[3]

# Watchdog: a hung test dumps every thread's stack and exits (the daemon
# started below stops by itself at the end of its --duration).
faulthandler.dump_traceback_later(180, exit=True)


def rlgd_binary() -> Path:
    """`RLGD_BIN`, else target/release/rlgd of this repository; missing is a
    failure, not a skip."""
    path = Path(os.environ.get("RLGD_BIN", REPO / "target" / "release" / "rlgd"))
    if not path.exists():
        pytest.fail(
            f"{path} not found: build it first (cargo build --release) or set RLGD_BIN",
            pytrace=False,
        )
    return path


@pytest.fixture(scope="session")
def prefix() -> str:
    return f"rlgpy{os.getpid()}_"


@pytest.fixture(scope="session")
def daemon(prefix):
    """`rlgd run` for 20 s on its built-in simulated gyro (2 kHz); yields the
    prefix once rlg/rate can be opened."""
    from rlg_client import NoDaemon, RateClient

    env = dict(os.environ, RLGD_IOX2_PREFIX=prefix)
    proc = subprocess.Popen(
        [str(rlgd_binary()), "run", "--duration", "20", "--quiet"],
        env=env,
        stdout=subprocess.DEVNULL,
    )
    try:
        t = time.monotonic()
        while True:
            try:
                RateClient(prefix=prefix, node_name="rlg-py-probe").close()
                break
            except NoDaemon:
                if time.monotonic() - t > 30 or proc.poll() is not None:
                    pytest.fail("rlgd run did not come up within 30 s", pytrace=False)
                time.sleep(0.05)
        yield prefix
    finally:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(timeout=5)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


@pytest.fixture
def python() -> str:
    return sys.executable
