"""A soak: a minute of device time, both wheels, corrupted and dropped bytes both ways.

``eccbridge run`` on the lockstep simulated rig at 1 Mbaud, CSV and Rerun recording on, with
faults injected in both directions. The run must end by itself with exit 0; every telemetry frame
the device sent is either a CSV row or counted lost; the host's bad-frame, lost-telemetry and
retransmit counters stay within what the injected faults can explain (one damaged byte destroys
at most two frames: a damaged delimiter merges two, a byte turned into a delimiter splits one);
the recording verifies and holds the CSV's samples; and the host's memory grows less than
:data:`RSS_GROWTH_BOUND_MB` over the run (on main it grew 114 -> 153 MB in 180 s).

The longer soak is ``benchmarks/bench_soak.py`` (10 minutes of real time at 1 kHz).
"""

from __future__ import annotations

import csv
import re
import threading
import time
from pathlib import Path
from typing import Any

import rerun_readback as rb
import serial
from click.testing import CliRunner

from eccbridge.cli import main
from sim_backend.faults import Direction

DEVICE_S = 60
URL = "sim://?lockstep=1&baud=1000000&corrupt_rate=2e-4&drop_rate=1e-4&seed=11&fault_dir=both"
PROFILE = f"w0=duty:-1@{DEVICE_S}s;w1=speed.sine:6:2:2@{DEVICE_S}s"
RSS_GROWTH_BOUND_MB = 24.0
"""Host RSS growth allowed from 10% into the run to its end (60 s of device time, recording on:
measured 9 MB here, all of it in the Rerun path; 0 without a recording)."""


def _rss_mb() -> float:
    with open("/proc/self/statm") as fh:
        return int(fh.read().split()[1]) * 4096 / 2**20


class RssSampler(threading.Thread):
    """RSS every 0.25 s while the run goes on."""

    def __init__(self) -> None:
        super().__init__(name="rss-sampler", daemon=True)
        self.samples: list[tuple[float, float]] = []
        self.stop = threading.Event()

    def run(self) -> None:
        t0 = time.monotonic()
        while not self.stop.wait(0.25):
            self.samples.append((time.monotonic() - t0, _rss_mb()))


def test_a_minute_of_faults_on_both_wheels(tmp_path: Path, monkeypatch: Any) -> None:
    links: list[Any] = []
    real = serial.serial_for_url

    def keep(url: str, *args: Any, **kwargs: Any) -> Any:
        port = real(url, *args, **kwargs)
        links.append(port.link)  # the simulated line, with the injector's counters
        return port

    monkeypatch.setattr(serial, "serial_for_url", keep)
    csv_path, rrd = tmp_path / "soak.csv", tmp_path / "soak.rrd"
    sampler = RssSampler()
    sampler.start()
    try:
        result = CliRunner().invoke(
            main,
            ["run", "--port", URL, "--rate", "500", "--profile", PROFILE, "--csv", str(csv_path),
             "--save", str(rrd), "--no-progress"],
        )  # fmt: skip
    finally:
        sampler.stop.set()
        sampler.join()
    assert result.exit_code == 0, result.output
    assert "Traceback" not in result.output

    # every telemetry frame the device sent is a row or counted lost
    with csv_path.open() as fh:
        rows = list(csv.DictReader(fh))
    seqs = [int(r["seq"]) for r in rows]
    assert seqs == sorted(seqs) and len(set(seqs)) == len(seqs)
    lost = int(re.search(r"telemetry lost (\d+)", result.stdout).group(1))  # type: ignore[union-attr]
    assert len(rows) + lost == seqs[-1] - seqs[0] + 1
    assert float(rows[-1]["t_s"]) - float(rows[0]["t_s"]) > DEVICE_S - 1

    # the counters stay within what the injected faults explain, and show them
    counters = links[0].injector.counters
    to_host = counters.corrupted[Direction.TO_HOST] + counters.dropped[Direction.TO_HOST]
    to_device = counters.corrupted[Direction.TO_DEVICE] + counters.dropped[Direction.TO_DEVICE]
    bad = int(re.search(r"errors: (\d+) bad frames", result.stdout).group(1))  # type: ignore[union-attr]
    retrans = int(re.search(r"(\d+) retransmits", result.stdout).group(1))  # type: ignore[union-attr]
    unanswered = int(re.search(r"(\d+) heartbeats unanswered", result.stdout).group(1))  # type: ignore[union-attr]
    assert to_host > 100 and to_device > 0, counters
    assert 0 < bad <= 2 * to_host
    assert 0 < lost <= 2 * to_host
    # a command or heartbeat goes unanswered only when its frame or its answer was damaged
    assert retrans + unanswered <= 2 * (to_host + to_device)

    # the recording is complete and valid, and holds the CSV's samples
    assert rb.verify(rrd).returncode == 0
    w0 = rb.read(rrd)["/telemetry/speed/w0"]
    assert w0.t_ns.size == len(rows)

    # memory: bounded growth from 10% into the run to its end
    samples = sampler.samples
    start = next(rss for t, rss in samples if t >= 0.1 * samples[-1][0])
    growth = max(rss for _, rss in samples) - start
    assert growth < RSS_GROWTH_BOUND_MB, (growth, samples[:: max(1, len(samples) // 10)])
