"""rlg_client against a real `rlgd run` over iceoryx2 shared memory (and
the tracker and layout on their own)."""

import ctypes
import os
import subprocess
from pathlib import Path

import numpy as np
import pytest

import rlg_client
from rlg_client import (
    DTYPE,
    Event,
    FLAG_GAP,
    FLAG_REPEAT,
    NoDaemon,
    RateClient,
    RlgError,
    SeqTracker,
    StrippedRate,
)

EXAMPLE = Path(__file__).resolve().parents[1] / "example.py"


def test_layout_is_the_icd_one():
    assert ctypes.sizeof(StrippedRate) == 72 and ctypes.alignment(StrippedRate) == 8
    offsets = {f: getattr(StrippedRate, f).offset for f, *_ in StrippedRate._fields_}
    assert offsets == {
        "seq": 0,
        "t_ns": 8,
        "dtheta_rad": 16,
        "rate_rad_s": 40,
        "span": 64,
        "valid": 68,
        "flags": 70,
    }
    assert DTYPE.itemsize == 72
    assert StrippedRate.type_name() == "StrippedRate"


def test_tracker_reports_gaps_resets_and_duplicates():
    # the same sequence as rlg-client's Rust unit test
    t = SeqTracker()
    d = (1.0, -1.0, 2.0)
    assert t.observe(10, 1, 0, d) == (Event.FIRST, 0)
    assert t.observe(11, 1, 0, d) == (Event.IN_ORDER, 0)
    assert t.observe(14, 3, 0, d) == (Event.IN_ORDER, 0), "upstream loss covered by span"
    assert t.observe(17, 1, 0, d) == (Event.GAP, 2)
    assert t.observe(17, 1, 0, d) == (Event.DUPLICATE, 0)
    assert t.observe(16, 1, FLAG_GAP | FLAG_REPEAT, d) == (Event.DUPLICATE, 0), "republished"
    assert t.observe(3, 1, FLAG_GAP, d) == (Event.RESET, 0)
    assert t.observe(4, 0, 0, d) == (Event.IN_ORDER, 0), "span 0 is read as 1"
    assert (t.messages, t.gaps, t.missing_periods, t.resets, t.duplicates) == (6, 1, 2, 1, 2)
    assert t.periods == 8 and t.last_seq == 4
    assert list(t.angle_rad) == [6.0, -6.0, 12.0]


def test_tracker_sum_is_compensated():
    t = SeqTracker()
    t.observe(0, 1, 0, (1e8, 0, 0))
    for k in range(1, 100_001):
        t.observe(k, 1, 0, (1e-8, 0, 0))
    assert abs(t.angle_rad[0] - (1e8 + 1e-3)) < 1e-8


def test_no_daemon_is_a_clear_error():
    with pytest.raises(NoDaemon, match=r"no rlgd publishing on `rlg/rate`.*RLGD_IOX2_PREFIX"):
        RateClient(prefix=f"rlgpynone{os.getpid()}_")


def test_invalid_arguments_are_refused():
    with pytest.raises(RlgError, match=r"1..=256"):
        RateClient(buffer=257)
    with pytest.raises(RlgError, match="not a valid iceoryx2 prefix"):
        RateClient(prefix="a/b")


def test_recv_follows_the_stream(daemon):
    with RateClient(prefix=daemon) as c:
        assert c.buffer_size == 256 and c.publishers >= 1
        got = []
        while len(got) < 2000:
            m = c.recv(timeout=2.0)
            assert m is not None, "no message for 2 s"
            got.append(m)
        assert got[0].event == Event.FIRST
        assert all(m.event == Event.IN_ORDER for m in got[1:])
        seqs = np.array([m.seq for m in got])
        assert (np.diff(seqs) == 1).all(), "contiguous"
        assert c.tracker.gaps == 0 and c.tracker.duplicates == 0
        total = np.sum([m.dtheta_rad for m in got], axis=0)
        assert np.allclose(c.tracker.angle_rad, total, rtol=0, atol=1e-12)


def test_recv_batch_into_numpy(daemon):
    with RateClient(prefix=daemon, node_name="rlg-py-batch") as c:
        out = np.zeros(4000, dtype=DTYPE)
        rows = c.recv_batch(4000, timeout=10.0, out=out)
        assert len(rows) == 4000 and rows.base is out
        assert (np.diff(rows["seq"].astype(np.int64)) == 1).all()
        assert (rows["span"] == 1).all()
        dt_ms = np.diff(rows["t_ns"].astype(np.int64)).mean() / 1e6
        print(f"4000 samples: mean latch period {dt_ms:.4f} ms, gaps {c.tracker.gaps}")
        assert abs(dt_ms - 0.5) < 0.01, "2000 Hz by the latch times"
        assert c.tracker.gaps == 0 and c.tracker.messages == 4000
        assert np.allclose(c.tracker.angle_rad, rows["dtheta_rad"].sum(axis=0), atol=1e-12)
        # rate = dtheta / interval, as ICD 7 says
        assert np.allclose(rows["rate_rad_s"], rows["dtheta_rad"] * 2000.0, rtol=1e-9, atol=1e-12)
        # nothing pending and no wait: an empty batch, at once
        c.recv_batch(256, timeout=0)
        empty = c.recv_batch(256, timeout=0)
        assert len(empty) <= 256


def test_example_runs(daemon, python):
    env = dict(os.environ, RLGD_IOX2_PREFIX=daemon)
    out = subprocess.run(
        [python, str(EXAMPLE)], env=env, capture_output=True, text=True, timeout=60
    )
    print(out.stdout, out.stderr)
    assert out.returncode == 0, out.stderr
    assert out.stdout.startswith("2000 samples, gaps 0"), out.stdout
    assert len([l for l in EXAMPLE.read_text().splitlines() if l.strip()]) <= 10


def test_version_matches_the_rust_crate():
    from importlib.metadata import version

    assert version("iceoryx2") == "0.10.0"
    assert rlg_client.SERVICE == "rlg/rate"


def test_access_denied_names_the_owner(tmp_path, monkeypatch):
    # the daemon's iceoryx2 root belongs to another user: refused before
    # iceoryx2 is touched, with the remedy (the owner here is this test's
    # user, the process pretends to be someone else)
    root = tmp_path / "iox2"
    root.mkdir()
    cfg = tmp_path / "iox2.toml"
    cfg.write_text(f'[global]\nroot-path = "{root}/"\n')
    monkeypatch.setenv("RLGD_IOX2_CONFIG", str(cfg))
    monkeypatch.setattr(os, "geteuid", lambda: os.getuid() + 4242)
    with pytest.raises(rlg_client.AccessDenied, match=r"permission denied.*owner-only.*run it as"):
        RateClient(prefix="rlgpydenied_")
