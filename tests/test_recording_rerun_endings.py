"""A recording is complete and valid however a run ends: Ctrl-C and a lost port.

(The normal end is checked in ``test_recording_rerun.py``.) ``rerun rrd verify`` fails on a file
without its footer, which only a closed stream writes, so these tests fail if any way out skips
the logger's ``close()``. The CSV of the same run says which samples the recording must hold.
"""

from __future__ import annotations

import os
import signal
import sys
from pathlib import Path

import numpy as np
import rerun as rr
import rerun_readback as rb
from cli_process import interrupt_a_run
from click.testing import CliRunner

from eccbridge.cli import main

ECCBRIDGE = str(Path(sys.executable).with_name("eccbridge"))


def _same_samples(csv_path: Path, rrd: Path) -> int:
    """The recording holds the CSV's samples (wheel 0 speed and counts at the same times)."""
    c = rb.read_csv(csv_path)
    s = rb.read(rrd)
    enc, w0 = s["/telemetry/encoder"], s["/telemetry/speed/w0"]
    n = c["t_s"].size
    assert n > 10
    assert enc.t_ns.size == n and w0.t_ns.size == n
    np.testing.assert_allclose(enc.t_ns / 1e9, c["t_s"], atol=1e-6)
    np.testing.assert_array_equal(enc.array()[:, 0], c["enc0"])
    np.testing.assert_allclose(w0.array()[:, 0], c["w0_rad_s"], rtol=1e-5, atol=1e-6)
    return n


def test_ctrl_c_leaves_a_valid_recording(tmp_path: Path) -> None:
    csv_path, rrd = tmp_path / "i.csv", tmp_path / "i.rrd"
    code, err = interrupt_a_run(
        ["--port", "sim://", "--profile", "w0=duty:-1@60s", "--no-progress", "--save", str(rrd)],
        csv_path, env={**os.environ, "RERUN_STRICT": "1"},
    )  # fmt: skip
    assert code == 130, err
    assert err.strip() == "eccbridge: error: interrupted"
    res = rb.verify(rrd)
    assert res.returncode == 0, res.stderr
    _same_samples(csv_path, rrd)


def test_lost_port_leaves_a_valid_recording(tmp_path: Path) -> None:
    rr.set_strict_mode(True)
    try:
        csv_path, rrd = tmp_path / "l.csv", tmp_path / "l.rrd"
        result = CliRunner().invoke(
            main,
            ["run", "--port", "sim://?lockstep=1&disconnect_after_s=1", "--profile",
             "w0=duty:-1@5s", "--csv", str(csv_path), "--save", str(rrd), "--no-progress"],
        )  # fmt: skip
    finally:
        rr.set_strict_mode(False)
    assert result.exit_code == 3 and "lost sim://" in result.stderr
    assert "warning" not in result.stderr  # the recording ended cleanly and silently
    res = rb.verify(rrd)
    assert res.returncode == 0, res.stderr
    n = _same_samples(csv_path, rrd)
    assert n > 50  # 76 Hz (the ground-truth cap at 115200 baud) for the 1 s before the pull


def test_sigterm_ends_a_run_as_cleanly_as_ctrl_c(tmp_path: Path) -> None:
    # On main SIGTERM killed the host at once: nothing printed, the motors left running, the
    # recording without its footer (rerun rrd verify failed).
    csv_path, rrd = tmp_path / "t.csv", tmp_path / "t.rrd"
    code, err = interrupt_a_run(
        ["--port", "sim://", "--profile", "w0=duty:-1@60s", "--no-progress", "--save", str(rrd)],
        csv_path, env={**os.environ, "RERUN_STRICT": "1"}, signum=signal.SIGTERM,
    )  # fmt: skip
    assert code == 143, err
    assert err.strip() == "eccbridge: error: terminated (SIGTERM)"
    res = rb.verify(rrd)
    assert res.returncode == 0, res.stderr
    _same_samples(csv_path, rrd)
    rows = csv_path.read_text().splitlines()
    assert rows[-1].count(",") == rows[0].count(",")  # the last row is whole
