"""Soak benchmark: ``eccbridge run`` for minutes in real time at 1 kHz, both wheels, with faults.

Run from the repository root (10 minutes by default)::

    .venv/bin/python benchmarks/bench_soak.py [--minutes 10]

The simulated rig is served on a pseudo-terminal at 1 Mbaud by a :class:`SimServer` in this
process (so that the fault injector's counters can be read at the end), with corrupted and
dropped bytes both ways; the host is the installed ``eccbridge run`` in a subprocess, asking for
1000 Hz telemetry (500 Hz granted with ground truth), writing the CSV and a Rerun recording. The
host's RSS and CPU time are read from ``/proc`` 10 s into the run and at its end.

Figures: frames received, telemetry rows and lost, bad frames, retransmits, heartbeats
unanswered; bytes damaged by the injector each way; the accounting (every telemetry frame the
device sent is a row or counted lost; counters within twice the damaged bytes); RSS at start
and end (and its ratio), and the host's CPU share (of one core). A soak has no faster baseline
to compare with: its ratios are end against start (memory) and CPU time against wall time.
"""

from __future__ import annotations

import argparse
import csv
import re
import subprocess
import sys
import tempfile
import threading
import time
from pathlib import Path

from sim_backend.faults import Direction
from sim_backend.transports.options import from_items
from sim_backend.transports.server import SimServer

FAULTS = (("baud", "1000000"), ("corrupt_rate", "1e-4"), ("drop_rate", "5e-5"), ("seed", "7"))
CLK_TCK = 100


def _proc(pid: int) -> tuple[float, float]:
    """(RSS in MB, CPU seconds user + system) of process ``pid``."""
    with open(f"/proc/{pid}/status") as fh:
        rss = next(int(line.split()[1]) for line in fh if line.startswith("VmRSS")) / 1024
    with open(f"/proc/{pid}/stat") as fh:
        fields = fh.read().rsplit(")", 1)[1].split()
    return rss, (int(fields[11]) + int(fields[12])) / CLK_TCK


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--minutes", type=float, default=10.0, help="real time to run [10]")
    args = ap.parse_args()
    seconds = max(20.0, args.minutes * 60.0)
    server = SimServer(from_items(FAULTS, allow_lockstep=False))
    serving = threading.Thread(target=server.serve, name="sim", daemon=True)
    serving.start()
    eccbridge = str(Path(sys.executable).with_name("eccbridge"))
    with tempfile.TemporaryDirectory() as tmp:
        csv_path, rrd = Path(tmp) / "soak.csv", Path(tmp) / "soak.rrd"
        profile = f"w0=duty:-1@{seconds:g}s;w1=speed.sine:6:2:2@{seconds:g}s"
        cmd = [eccbridge, "run", "--port", server.path, "--baud", "1000000", "--rate", "1000",
               "--profile", profile, "--csv", str(csv_path), "--save", str(rrd),
               "--no-progress"]  # fmt: skip
        t0 = time.monotonic()
        host = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        start: tuple[float, float] | None = None
        end = (0.0, 0.0)
        peak = 0.0
        t_start = t_end = t0
        while host.poll() is None:
            time.sleep(1.0)
            try:
                now = _proc(host.pid)
            except (FileNotFoundError, StopIteration, ProcessLookupError):
                break
            peak = max(peak, now[0])
            if start is None and time.monotonic() - t0 >= 10.0:
                start = now
                t_start = time.monotonic()
            end = now
            t_end = time.monotonic()
        out, err = host.communicate()
        wall = time.monotonic() - t0
        server.stop()
        serving.join(5)
        counters = server.link.injector.counters
        # telemetry the device itself skipped because its transmit ring was full (not a fault)
        sender = getattr(getattr(server.link.device, "fw", None), "out", None)
        skipped = int(getattr(sender, "tel_dropped", 0))
        with csv_path.open() as fh:
            rows = list(csv.DictReader(fh))
        verify = subprocess.run(
            [str(Path(sys.executable).with_name("rerun")), "rrd", "verify", str(rrd)],
            capture_output=True, text=True, check=False,
        )  # fmt: skip
    server.close()

    def num(pattern: str) -> int:
        m = re.search(pattern, out)
        return int(m.group(1)) if m else -1

    frames, lost, bad = (
        num(r"frames: (\d+)"),
        num(r"telemetry lost (\d+)"),
        num(r"(\d+) bad frames"),
    )
    retrans, unanswered = num(r"(\d+) retransmits"), num(r"(\d+) heartbeats unanswered")
    seqs = [int(r["seq"]) for r in rows]
    sent = seqs[-1] - seqs[0] + 1 if seqs else 0
    to_host = counters.corrupted[Direction.TO_HOST] + counters.dropped[Direction.TO_HOST]
    to_device = counters.corrupted[Direction.TO_DEVICE] + counters.dropped[Direction.TO_DEVICE]
    explained = bad <= 2 * to_host and lost <= 2 * to_host + skipped
    accounted = len(rows) + lost == sent and explained
    s_rss, s_cpu = start or end
    cpu_share = (end[1] - s_cpu) / max(1e-9, t_end - t_start) if start else float("nan")
    print(f"soak: {wall:.0f} s of real time, exit {host.returncode}, rrd verify "
          f"{'ok' if verify.returncode == 0 else 'FAILED'}")  # fmt: skip
    print("| figure | value |\n|---|---|")
    for name, value in (
        ("frames received", f"{frames}"),
        ("telemetry rows (CSV) / lost / sent", f"{len(rows)} / {lost} / {sent}"),
        ("telemetry the device skipped (line full)", f"{skipped}"),
        ("bytes damaged to host / to device", f"{to_host} / {to_device}"),
        ("bad frames dropped", f"{bad}"),
        ("retransmits / heartbeats unanswered", f"{retrans} / {unanswered}"),
        ("every telemetry frame a row or counted lost", "yes" if accounted else "NO"),
        ("host RSS at 10 s / end / peak", f"{s_rss:.0f} / {end[0]:.0f} / {peak:.0f} MB"),
        ("RSS end / start", f"{end[0] / s_rss:.3f}" if s_rss else "-"),
        ("host CPU (one core)", f"{cpu_share * 100:.1f} %"),
        (
            "host line and reader",
            next((x[6:] for x in out.splitlines() if x.startswith("line: ")), "-"),
        ),
    ):
        print(f"| {name} | {value} |")
    if host.returncode != 0:
        print(err[-2000:], file=sys.stderr)
    return 0 if host.returncode == 0 and accounted and verify.returncode == 0 else 1


if __name__ == "__main__":
    sys.exit(main())
