"""Benchmark of the Python stream decoder on a long stream of telemetry frames.

Run: ``.venv/bin/python benchmarks/bench_protocol.py [--frames N] [--repeat R] [--check]``

Goals (issue 3): at least 200,000 frames/s on one core, and under 5% of a core at the line's
highest telemetry rate at 1,000,000 baud (1785 Hz, docs/protocol.md §6). The stream imitates a
running rig (counts, speeds and timestamps that change every frame, some fields at 0), fed in the
chunk sizes a serial port returns. Two baselines run on the same frames in the same process, so the
numbers can be read on any machine: the bare ``struct.unpack_from`` of the payloads (a floor no
decoder in Python can beat) and a naive byte-at-a-time decoder (textbook COBS, CRC, unpack).
"""

from __future__ import annotations

import argparse
import math
import sys
import time
from collections.abc import Callable, Sequence

from eccbridge import protocol as p

LINE_RATE_HZ = 1785
"""Highest TELEMETRY rate at 1 Mbaud (100,000 bytes/s / 56 bytes per frame)."""
GT_RATE_HZ = 862
"""Highest TELEMETRY + GROUND_TRUTH pair rate at 1 Mbaud."""
CHUNKS = (64, 256, 1024, 4096)
GOAL_FPS = 200_000
GOAL_SHARE = 0.05


def telemetry_stream(n: int) -> list[bytes]:
    """``n`` frames of a wheel pair running at about 12 and 7 rad/s, sampled at 1785 Hz."""
    frames = []
    dt = 1 / LINE_RATE_HZ
    for k in range(n):
        t = k * dt
        w0 = 12.0 + 0.8 * math.sin(2 * math.pi * 2.0 * t)
        w1 = 7.0 + 0.5 * math.cos(2 * math.pi * 1.3 * t)
        msg = p.Telemetry(
            t_us=int(t * 1e6) & 0xFFFFFFFF,
            tel_seq=k,
            enc0=int(12.0 * t * 1200 / (2 * math.pi)),
            enc1=-int(7.0 * t * 1200 / (2 * math.pi)),
            w0_rad_s=w0,
            w1_rad_s=-w1,
            sp0_rad_s=12.0,
            sp1_rad_s=-7.0,
            duty0_q15=int(32767 * 0.42 * w0 / 12.0),
            duty1_q15=-int(32767 * 0.3 * w1 / 7.0),
            flags=p.TelemetryFlag.SATURATED1 if k % 97 == 0 else 0,
            mode0=p.WheelMode.SPEED,
            mode1=p.WheelMode.SPEED,
            loop_max_us=380 + k % 61,
            overruns=0,
            rx_errors=k // 50_000,
            rx_overflows=0,
        )
        frames.append(p.encode(msg, k & 0xFFFF))
    return frames


def ground_truth_stream(n: int) -> list[bytes]:
    """``n`` TELEMETRY + GROUND_TRUTH pairs, as a simulated device sends them."""
    out = []
    for k, tel in enumerate(telemetry_stream(n)):
        gt = p.GroundTruth(
            k * 1160,
            0.001 * k,
            -0.0002 * k,
            0.01,
            0.05,
            -0.01,
            0.2,
            9.8,
            0.3,
            -0.1,
            0.02 * k % 6.28,
            0.013 * k % 6.28,
            k % 2,
            0,
            0,
        )
        out += [tel, p.encode(gt, (k + 1) & 0xFFFF)]
    return out


def chunked(data: bytes, size: int) -> list[bytes]:
    return [data[i : i + size] for i in range(0, len(data), size)]


def best_rate(run: Callable[[], int], repeat: int) -> float:
    """Frames per second of the fastest of ``repeat`` runs (``run`` returns its frame count)."""
    best = 0.0
    for _ in range(repeat):
        t0 = time.perf_counter()
        count = run()
        best = max(best, count / (time.perf_counter() - t0))
    return best


def stream_decoder(chunks: list[bytes], expect: int) -> Callable[[], int]:
    def run() -> int:
        dec = p.StreamDecoder()
        n = 0
        for chunk in chunks:
            n += len(dec.feed(chunk))
        assert n == expect and dec.stats.dropped == 0
        return n

    return run


def naive_decoder(data: bytes) -> Callable[[], int]:
    """Byte at a time: buffer until 0x00, general COBS decode, CRC, unpack."""

    def run() -> int:
        buf = bytearray()
        n = 0
        for byte in data:
            if byte:
                buf.append(byte)
                continue
            raw = p.cobs_decode(buf)
            buf.clear()
            if p.crc16_ccitt(raw[:-2]) != int.from_bytes(raw[-2:], "little"):
                continue
            p.spec_of(raw[0]).unpack(raw)
            n += 1
        return n

    return run


def unpack_floor(frames: list[bytes]) -> Callable[[], int]:
    raws = [p.cobs_decode(f[:-1]) for f in frames]
    unpack_from = p.spec_of("TELEMETRY").struct.unpack_from

    def run() -> int:
        for raw in raws:
            unpack_from(raw, 4)
        return len(raws)

    return run


def main(argv: Sequence[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0] if __doc__ else None)
    parser.add_argument(
        "--frames", type=int, default=100_000, help="telemetry frames in the stream"
    )
    parser.add_argument("--repeat", type=int, default=3, help="runs per row; the best one counts")
    parser.add_argument("--check", action="store_true", help="exit 1 if a goal is missed")
    args = parser.parse_args(argv)

    frames = telemetry_stream(args.frames)
    data = b"".join(frames)
    rows: list[tuple[str, str, float, float]] = []  # name, chunk, frames/s, rate for CPU share
    for size in CHUNKS:
        fps = best_rate(stream_decoder(chunked(data, size), len(frames)), args.repeat)
        rows.append(("StreamDecoder, TELEMETRY", str(size), fps, LINE_RATE_HZ))
    pairs = ground_truth_stream(args.frames // 2)
    pair_data = b"".join(pairs)
    fps = best_rate(stream_decoder(chunked(pair_data, 1024), len(pairs)), args.repeat)
    rows.append(("StreamDecoder, TELEMETRY+GROUND_TRUTH", "1024", fps, 2 * GT_RATE_HZ))
    subset = frames[: max(1, args.frames // 10)]
    fps_naive = best_rate(naive_decoder(b"".join(subset)), args.repeat)
    rows.append(("baseline: naive byte-at-a-time", "-", fps_naive, LINE_RATE_HZ))
    fps_floor = best_rate(unpack_floor(frames), args.repeat)
    rows.append(("baseline: struct.unpack_from only", "-", fps_floor, LINE_RATE_HZ))

    print(f"{len(data):,} bytes, {len(frames):,} TELEMETRY frames of {len(frames[0])} bytes")
    print(f"{'decoder':<40} {'chunk':>6} {'frames/s':>11} {'us/frame':>9} {'CPU @ line rate':>16}")
    for name, chunk, fps, rate in rows:
        share = rate / fps
        print(f"{name:<40} {chunk:>6} {fps:>11,.0f} {1e6 / fps:>9.2f} {share:>15.2%}")
    worst = min(fps for name, _, fps, _ in rows if name == "StreamDecoder, TELEMETRY")
    share = LINE_RATE_HZ / worst
    print(
        f"worst chunk size: {worst:,.0f} frames/s (goal >= {GOAL_FPS:,}), "
        f"{share:.2%} of a core at {LINE_RATE_HZ} Hz (goal < {GOAL_SHARE:.0%}); "
        f"{worst / fps_naive:.1f}x the naive decoder, {fps_floor / worst:.1f}x the unpack floor"
    )
    met = worst >= GOAL_FPS and share < GOAL_SHARE
    print("goals met" if met else "GOALS MISSED")
    return 1 if args.check and not met else 0


if __name__ == "__main__":
    sys.exit(main())
