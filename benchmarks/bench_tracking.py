"""Camera benchmark: tracking and rendering speed against real time, frame-to-pose latency.

Run from the repository root::

    .venv/bin/python benchmarks/bench_tracking.py [--seconds S] [--repeat N] [--check]

The baseline is real time itself, measured in the same run: a clip of the paper's forth run,
filmed by the simulated camera at 640x480 and 60 fps with the default noise and exposure (the
body sliding, the eccentric spinning: motion blur on), is

* **rendered** again from its recorded states (the renderer alone), and
* **tracked** frame by frame from the rendered pictures (detection, corner refinement, pose,
  disc angles, LED), and once more from the decoded Motion-JPEG file (decoding included);

each ratio is the clip's duration over the CPU time it took (``time.process_time`` with OpenCV
held to one thread: "4x real time on one core" means a live camera costs under a quarter of a
core), best and median of ``--repeat`` runs. The **latency** is measured live: the simulated
camera on a real-time ``sim://`` rig, its frames tracked by the control loop's pose source; the
time from a frame being handed over to its pose being published, median and 95th percentile,
with the machine's load average while it was measured (latency depends on it, ratios less).
``--check`` exits 1 when a goal is missed: tracking >= 4x, rendering >= 2x, latency < 10 ms.
"""

from __future__ import annotations

import argparse
import os
import statistics
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from eccbridge.rig import Rig
from eccbridge.vision import calibration as cal
from eccbridge.vision.frames import VideoFile
from eccbridge.vision.live import CameraPoseSource
from eccbridge.vision.tracker import Tracker
from sim_backend.camera import live as sim_live
from sim_backend.camera.optics import CameraSpec
from sim_backend.camera.render import Renderer
from sim_backend.camera.video import open_writer

GOALS = {"tracking": 4.0, "tracking + decoding": None, "rendering": 2.0}
LATENCY_GOAL_MS = 10.0


class JobCamera(sim_live.LiveCamera):
    """A camera that keeps what it would render (states, exposure, LED) and never waits."""

    def __init__(self, spec: CameraSpec) -> None:
        super().__init__(spec, lockstep=False)
        self.jobs: list[Any] = []

    def _push(self, job: Any) -> None:
        self.jobs.append(job)


def film(seconds: float, spec: CameraSpec) -> tuple[list[Any], list[np.ndarray], list[np.ndarray]]:
    """The jobs of ``seconds`` of the forth run (after 0.5 s at rest) and their pictures; the
    pictures of the rest for the calibration."""
    cam = JobCamera(spec)
    with Rig.open("sim://?lockstep=1") as rig:
        link = rig.port.link  # type: ignore[attr-defined]
        link.device = sim_live.CameraTap(link.device, cam)
        rig.sleep(0.5)
        still = len(cam.jobs)
        rig.set_duty(-1.0, 0.0)
        rig.sleep(seconds)
    rng = np.random.default_rng(1)
    images = [
        cam.renderer.render(j.states, j.led, t0_s=j.t0_s, t1_s=j.t1_s, rng=rng) for j in cam.jobs
    ]
    return cam.jobs[still:], images[:still], images[still:]


def best_median(values: list[float]) -> tuple[float, float]:
    return max(values), statistics.median(values)


def ratio(seconds: float, work: Any) -> float:
    c0 = time.process_time()
    work()
    return seconds / (time.process_time() - c0)


def measure_latency(
    seconds: float, spec: CameraSpec, calib: cal.Calibration, port: str
) -> tuple[list[float], list[float]]:
    """Frame-to-pose latencies (s) of the live pose source on the simulated rig at ``port``, and
    the tracking thread's CPU time of each frame (s)."""
    with Rig.open(port) as rig:
        camera = sim_live.attach(rig.port, spec)
        source = CameraPoseSource(camera, calib, clock=rig.clock, name="camera:sim").start()
        try:
            rig.set_duty(-1.0, 0.0)
            rig.sleep(seconds)
            end = time.monotonic() + 10.0  # a busy machine: wait for enough frames to measure
            while len(source.latencies_s) < 20 and time.monotonic() < end:
                rig.sleep(0.1)
        finally:
            source.close()
    return source.latencies_s, source.cpu_s


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("--seconds", type=float, default=3.0, help="clip length (device s)")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--check", action="store_true", help="exit 1 if a goal is missed")
    args = ap.parse_args(argv)
    cv2.setNumThreads(1)
    spec = CameraSpec()
    jobs, still, frames = film(args.seconds, spec)
    duration = len(frames) / spec.fps
    calib = cal.from_rig(still, spec.size)
    with tempfile.TemporaryDirectory() as tmp:
        path = Path(tmp) / "clip.avi"
        writer = open_writer(path, spec.size, spec.fps, spec.jpeg_quality)
        for image in frames:
            writer.write(image)
        writer.release()

        renderer = Renderer(spec)  # its textures and floor are made once per camera
        rng = np.random.default_rng(2)

        def render() -> None:
            for j in jobs:
                renderer.render(j.states, j.led, t0_s=j.t0_s, t1_s=j.t1_s, rng=rng)

        def track() -> None:
            tracker = Tracker(calib)
            for k, image in enumerate(frames):
                tracker.track(image, k, k / spec.fps)

        def track_file() -> None:
            tracker = Tracker(calib)
            video = VideoFile(path)
            while (f := video.read()) is not None:
                tracker.track(f.image, f.index, f.t_s)
            video.close()

        results: dict[str, list[float]] = {k: [] for k in GOALS}
        for _ in range(args.repeat):
            results["rendering"].append(ratio(duration, render))
            results["tracking"].append(ratio(duration, track))
            results["tracking + decoding"].append(ratio(duration, track_file))
    load_before = os.getloadavg()[0]
    live = {
        "latency, real time": measure_latency(args.seconds, spec, calib, "sim://"),
        "latency, lockstep": measure_latency(args.seconds, spec, calib, "sim://?lockstep=1"),
    }
    load = (load_before, os.getloadavg()[0])
    print(
        f"camera: {spec.width_px}x{spec.height_px} at {spec.fps:g} fps, noise {spec.noise:g}, "
        f"exposure {spec.exposure_s * 1e3:g} ms; clip {len(frames)} frames of the forth run "
        f"({duration:.2f} s); OpenCV on 1 thread; CPU time; best / median of {args.repeat}"
    )
    print(f"{'measure':<24} {'best':>10} {'median':>10} {'goal':>8}")
    failed = []
    for name, goal in GOALS.items():
        best, median = best_median(results[name])
        shown = f">= {goal:g}x" if goal else "-"
        print(f"{name:<24} {best:>9.1f}x {median:>9.1f}x {shown:>8}")
        if goal is not None and median < goal:
            failed.append(name)
    print(f"{'frame to pose':<24} {'median':>10} {'95%':>10} {'goal':>8} {'CPU median':>11}")
    for name, (lat, cpu) in live.items():
        if not lat:
            print(f"{name:<24} no frame was tracked")
            failed.append(name)
            continue
        med = 1e3 * statistics.median(lat)
        p95 = 1e3 * sorted(lat)[int(0.95 * (len(lat) - 1))]
        print(
            f"{name:<24} {med:>8.2f}ms {p95:>8.2f}ms {'< 10 ms':>8} "
            f"{1e3 * statistics.median(cpu):>9.2f}ms ({len(lat)} frames)"
        )
        if med >= LATENCY_GOAL_MS:
            failed.append(name)
    print(
        "(real time: the simulated device runs in this process too and shares its interpreter;"
        " lockstep: it waits while a frame is tracked, the pipeline's own latency; CPU: the"
        " tracking thread's CPU time per frame, its latency on an idle core)"
    )
    print(
        f"machine load during the latency runs: 1-minute load average {load[0]:.1f} before, "
        f"{load[1]:.1f} after, on {os.cpu_count()} cores"
    )
    if failed and args.check:
        print("missed: " + ", ".join(failed))
        return 1
    return 0


if __name__ == "__main__":
    sys.exit(main())
