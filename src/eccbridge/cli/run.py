"""``eccbridge run``: run a wheel-speed profile on a rig, record it, summarise it.

The profile runs on the device (host latency does not shape the motion); the host switches the
segments of sequences, records every telemetry row to the CSV as it arrives (flushed at least
every 0.1 s), shows a progress bar on standard error and prints a summary on standard output.
The wheels are stopped on every way out: the end, an error, Ctrl-C, SIGTERM.

A run the device ends on its own (its host watchdog tripped, the simulated model stopped, a
profile aborted, the port reopened under it) still prints its summary, with an ``ended:`` line,
and then fails with that error's one line and exit code.
"""

from __future__ import annotations

import math
import sys
from dataclasses import dataclass
from pathlib import Path

import click
from click._termui_impl import ProgressBar

from eccbridge import profiles
from eccbridge import protocol as p
from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.output import Report, json_option
from eccbridge.cli.poseopts import open_pose, pose_options
from eccbridge.cli.recordopts import (
    RecordingRequest,
    recording_options,
    start_recording,
    stop_recording,
)
from eccbridge.cli.rigopts import PORT_HELP, baud_option, connect_options, open_rig, port_option
from eccbridge.cli.values import FiniteFloat
from eccbridge.errors import EccbridgeError
from eccbridge.recording import CsvWriter
from eccbridge.rig import HostTimeoutError, ModelStoppedError, Rig, Sample

RPM = 60.0 / (2.0 * math.pi)


@dataclass
class RunSummary:
    """The run's one listener: it writes the CSV row and accumulates what the summary reports,
    so that the summary counts exactly the samples the CSV holds."""

    csv: CsvWriter | None = None
    first: Sample | None = None
    last: Sample | None = None
    first_truth: p.GroundTruth | None = None
    last_truth: p.GroundTruth | None = None
    rows: int = 0

    def __call__(self, sample: Sample) -> None:
        if self.csv is not None:
            self.csv(sample)
        if self.first is None:
            self.first = sample
        self.last = sample
        if sample.truth is not None:
            if self.first_truth is None:
                self.first_truth = sample.truth
            self.last_truth = sample.truth
        self.rows += 1

    def report(
        self, rig: Rig, profile: profiles.Profile, ended: EccbridgeError | None = None
    ) -> Report:
        """The summary, one fact per line or one JSON document (``ended``: what the device ended
        the run with)."""
        out = Report("run")
        out.add("profile", {"name": profile.name, "inline": profile.inline()},
                f"profile: {profile.name} ({profile.inline()})")  # fmt: skip
        assert rig.info is not None
        cpr = rig.info.counts_per_rev
        if self.first is not None and self.last is not None:
            span = self.last.t_s - self.first.t_s
            a, b = self.first.telemetry, self.last.telemetry
            revs = ((b.enc0 - a.enc0) / cpr, (b.enc1 - a.enc1) / cpr)
            out.add("duration_s", span, f"duration: {span:.2f} s of device time")
            out.add("revolutions", {"w0": revs[0], "w1": revs[1]},
                    f"revolutions: w0 {revs[0]:+.2f}, w1 {revs[1]:+.2f}")  # fmt: skip
            if span > 0:
                w = [2 * math.pi * r / span for r in revs]
                out.add(
                    "mean_wheel_speed_rad_s", {"w0": w[0], "w1": w[1]},
                    f"mean wheel speed: w0 {w[0]:+.2f} rad/s ({w[0] * RPM:+.0f} rpm), "
                    f"w1 {w[1]:+.2f} rad/s ({w[1] * RPM:+.0f} rpm)",
                )  # fmt: skip
        else:
            out.add("duration_s", None, "no telemetry received")
        if self.first_truth is not None and self.last_truth is not None:
            g0, g1 = self.first_truth, self.last_truth
            d = (g1.x_m - g0.x_m, g1.y_m - g0.y_m, math.degrees(g1.theta_rad - g0.theta_rad))
            out.add(
                "displacement", {"x_m": d[0], "y_m": d[1], "theta_deg": d[2]},
                f"displacement: x {d[0]:+.4f} m, y {d[1]:+.4f} m, theta {d[2]:+.2f} deg "
                "(ground truth)",
            )  # fmt: skip
        else:
            out.add("displacement", None, "displacement: unknown (no pose source)")
        st = rig.stats
        causes = ", ".join(f"{k} {v}" for k, v in sorted(st.dropped.items()))
        out.add(
            "frames", {"received": st.frames_ok, "telemetry_recorded": self.rows,
                       "telemetry_lost": st.telemetry_lost},
            f"frames: {st.frames_ok} received, telemetry {self.rows} recorded, "
            f"telemetry lost {st.telemetry_lost}",
        )  # fmt: skip
        out.add(
            "errors", {"bad_frames_dropped": st.dropped_total, "dropped": dict(st.dropped),
                       "retransmits": st.retransmits,
                       "heartbeats_unanswered": st.heartbeats_unanswered,
                       "host_timeouts": st.host_timeouts, "reconnects": st.reconnects},
            f"errors: {st.dropped_total} bad frames dropped ({causes}), "
            f"{st.retransmits} retransmits, {st.heartbeats_unanswered} heartbeats unanswered, "
            f"{st.host_timeouts} host timeouts, {st.reconnects} reconnects",
        )  # fmt: skip
        out.add(
            "line", {"round_trip": rig.round_trip.summary(),
                     "reader_stall_max_s": st.reader_gap_max_s},
            f"line: {rig.round_trip.summary()}; longest reader stall "
            f"{st.reader_gap_max_s * 1e3:.0f} ms",
        )  # fmt: skip
        if self.csv is not None:
            out.add("csv", {"path": self.csv.path, "rows": self.csv.rows},
                    f"csv: {self.csv.path} ({self.csv.rows} rows)")  # fmt: skip
        if ended is not None:
            out.add("ended", str(ended), f"ended: {ended}")
        return out


@click.command(cls=OneLineCommand, help=f"Run a wheel-speed profile on the rig. PORT: {PORT_HELP}")
@port_option
@json_option
@click.option(
    "--profile",
    "profile_spec",
    required=True,
    help="A profile TOML file (examples/profiles/forth.toml) or an inline profile "
    "(w0=duty:1.0@8s, w0=speed.phase:13.1:3@11rev; see docs/host.md).",
)
@click.option(
    "--duration", "duration_s", type=FiniteFloat(0, lo_open=True), default=None,
    help="Stop after S seconds even if the profile goes on.",
)  # fmt: skip
@click.option("--csv", "csv_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Write every telemetry row to this CSV file.")  # fmt: skip
@click.option("--rate", "rate_hz", type=click.IntRange(1, 10_000), default=100, show_default=True,
              help="Telemetry rate asked for (the device may grant less).")  # fmt: skip
@click.option("--reconnect", is_flag=True, help="Reopen a lost port and restore the commands.")
@click.option("--no-progress", is_flag=True, help="No progress bar.")
@pose_options
@recording_options
@baud_option
@connect_options
@one_line_errors
def command(
    port: str | None,
    profile_spec: str,
    duration_s: float | None,
    csv_path: Path | None,
    rate_hz: int,
    reconnect: bool,
    no_progress: bool,
    pose_text: str,
    calib_path: Path | None,
    pose_lost_s: float,
    recording: RecordingRequest,
    baud: int,
    connect_timeout_s: float,
    reset_wait_s: float | None,
) -> None:
    """Open, upload, run, record, stop, summarise."""
    profile = profiles.load(profile_spec)
    summary = RunSummary()
    ended: EccbridgeError | None = None
    with (
        open_rig(port, baud, connect_timeout_s, reset_wait_s, reconnect=reconnect) as rig,
        open_pose(rig, pose_text, calib_path, pose_lost_s, sync_csv=csv_path) as pose,
    ):
        assert rig.info is not None
        truth = rig.info.has(p.Capability.GROUND_TRUTH)
        if csv_path is not None:
            summary.csv = CsvWriter(csv_path, truth=truth, **pose.csv_columns())
        recorders = None
        try:
            meta = {"command": "run", "profile": f"{profile.name} ({profile.inline()})",
                    "parameters": f"rate {rate_hz} Hz, duration {duration_s}, "
                    f"reconnect {reconnect}"}  # fmt: skip
            recorders = start_recording(rig, recording, meta)
            pose.record_to(recorders.rerun if recorders is not None else None)
            rig.add_listener(summary)
            rig.add_listener(pose.watchdog)
            rig.reset_encoders()  # the wheels hang still: angle 0 is the paper's phi = 0
            rig.set_telemetry(rate_hz, ground_truth=truth)
            progress: ProgressBar[int] = click.progressbar(
                length=1000,
                label=f"{profile.name} on {rig.port_name}",
                file=sys.stderr,
                show_eta=True,
                hidden=no_progress,
            )
            with progress as bar:
                done = [0]

                def on_progress(pr: profiles.ProfileProgress) -> None:
                    step = int(pr.fraction * 1000) - done[0]
                    if step > 0:
                        bar.update(step)
                        done[0] += step

                try:
                    profiles.run_profile(
                        rig, profile, duration_s=duration_s, on_progress=on_progress
                    )
                except (HostTimeoutError, ModelStoppedError, profiles.ProfileAbortedError) as exc:
                    ended = exc  # the device ended the run: summary first, then the error
        finally:
            rig.remove_listener(summary)
            rig.remove_listener(pose.watchdog)
            stop_recording(rig, recorders)  # removed at once after the CSV: the same samples
            if summary.csv is not None:
                summary.csv.close()
        report = summary.report(rig, profile, ended)
        report.add_lines("pose_summary", pose.summary_lines())
        if recording.save is not None:
            save = recording.save
            report.add("recording", save, f"recording: {save} (open it with: rerun {save})")
        if recording.mcap is not None:
            report.add("mcap", recording.mcap, f"mcap: {recording.mcap}")
        report.emit()
    if ended is not None:
        raise ended
