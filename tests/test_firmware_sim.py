"""The real firmware (Uno ELF) in simavr, in lockstep with the Python physics (issue 8).

The same host paths as against the virtual device: the ``sim://?firmware=...`` URL in-process and
``eccbridge sim --firmware`` on a pseudo-terminal. Missing tools (avr-gcc, gcc, libsimavr-dev)
skip these tests, or fail them with ``ECCBRIDGE_REQUIRE_FIRMWARE_TOOLS=1``.
"""

from __future__ import annotations

import csv
import os
import subprocess
import sys
from collections.abc import Iterator
from pathlib import Path

import pytest
import serial
from click.testing import CliRunner

import sim_backend.transports  # noqa: F401  (registers sim://)
from eccbridge import protocol as p
from eccbridge.cli import main
from eccbridge.rig import Rig
from eccbridge.rig.errors import DeviceRefusedError
from sim_backend.device import firmware as fw

sys.path.insert(0, str(Path(__file__).parent / "conformance"))
from backends import firmware_elf

CLI = [sys.executable, "-c", "from eccbridge.cli import main; main()"]


@pytest.fixture(scope="module")
def elf() -> str:
    return firmware_elf()


def url(elf: str, extra: str = "") -> str:
    return f"sim://?firmware={elf}&lockstep=1{extra}"


def frames_of(port: serial.SerialBase, seconds: float) -> list[p.Frame]:
    """Everything the device sends in ``seconds`` of device time (lockstep)."""
    dec = p.StreamDecoder()
    out: list[p.Frame] = []
    end = port.link.now_s + seconds  # type: ignore[attr-defined]
    while port.link.now_s < end:  # type: ignore[attr-defined]
        out += dec.feed(port.read(4096))
    return out


def send(port: serial.SerialBase, msg: object, seq: int) -> None:
    port.write(p.encode(msg, seq))  # type: ignore[arg-type]


def test_harness_builds_warning_free_into_its_cache(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, elf: str
) -> None:
    from sim_backend.avr import build

    monkeypatch.setenv("ECCBRIDGE_CACHE_DIR", str(tmp_path))
    lib = build.library_path()
    assert lib.parent == tmp_path and lib.is_file()
    assert "-Werror" in build.CFLAGS and "-Wextra" in build.CFLAGS
    assert build.library_path() == lib  # cached: same name for the same source
    assert not list(tmp_path.glob(".harness-*"))


def test_handshake_differs_only_in_board_and_firmware(elf: str) -> None:
    with Rig.open(url(elf)) as real, Rig.open("sim://?lockstep=1") as virtual:
        a, b = real.info, virtual.info
        assert a is not None and b is not None
        assert a.board_name == "uno" and b.board_name == "virtual"
        assert a.reply.protocol_version == b.reply.protocol_version
        assert a.reply.schema_hash == b.reply.schema_hash
        assert a.reply.control_rate_hz == b.reply.control_rate_hz == fw.CONTROL_RATE_HZ
        assert a.reply.counts_per_rev == b.reply.counts_per_rev
        assert a.reply.max_telemetry_hz == b.reply.max_telemetry_hz
        assert not a.has(p.Capability.GROUND_TRUTH) and b.has(p.Capability.GROUND_TRUTH)


def test_motor_outputs_and_encoder_edges_close_the_loop(elf: str) -> None:
    """Same commands to the firmware and to the virtual device: the same wheel motion."""
    runs: list[list[tuple[int, int]]] = []
    for port in (url(elf), "sim://?lockstep=1"):
        with Rig.open(port) as rig:
            rig.set_telemetry(100)
            rig.set_duty(d0=0.5, d1=-0.25)
            counts = []
            for _ in range(6):
                rig.sleep(0.1)
                assert rig.latest is not None
                counts.append((rig.latest.telemetry.enc0, rig.latest.telemetry.enc1))
            dev = rig._port.link.device  # type: ignore[attr-defined]
            if port.startswith("sim://?firmware"):
                d0, d1 = dev.motor_duty  # what the harness read from OCR0B/OCR0A, COM, IN1/IN2
                assert d0 == pytest.approx((fw.pwm8(0.5) + 1) / 256, abs=1e-6)  # (OCR+1)/256
                assert d1 == pytest.approx(-(fw.pwm8(0.25) + 1) / 256, abs=1e-6)
                c0, c1 = dev.counts
                assert abs(counts[-1][0] - c0) < 30 and abs(counts[-1][1] - c1) < 30
        runs.append(counts)
    real, virtual = runs
    # it moved: wheel 1 at -0.25 lifts the planar body's 0.5 kg transversal eccentric ~25 deg
    assert max(abs(v[1]) for v in virtual) > 100
    for (a0, a1), (b0, b1) in zip(real, virtual, strict=True):
        assert abs(a0 - b0) <= 10 and abs(a1 - b1) <= 10, (real, virtual)


def test_run_profile_through_the_url(tmp_path: Path, elf: str) -> None:
    out = tmp_path / "run.csv"
    res = CliRunner().invoke(
        main, ["run", "--port", url(elf), "--profile", "w0=duty:-1@1s", "--csv", str(out)]
    )
    assert res.exit_code == 0, res.stderr
    assert "telemetry lost 0" in res.stdout
    with out.open() as f:
        rows = list(csv.DictReader(f))
    assert len(rows) > 50
    assert min(float(r["duty0"]) for r in rows) == pytest.approx(-1.0, abs=1e-3)
    assert float(rows[-1]["duty0"]) == 0.0


def test_goto_is_refused_without_ground_truth(elf: str) -> None:
    res = CliRunner().invoke(main, ["goto", "--port", url(elf), "--target", "0.01"])
    assert res.exit_code == 2 and res.stderr.startswith("eccbridge: error: "), res.stderr
    assert res.stderr.count("\n") == 1


def test_watchdog_stops_the_wheels_of_a_silent_host(elf: str) -> None:
    port = serial.serial_for_url(url(elf), timeout=0.05)
    try:
        frames_of(port, 0.05)
        send(port, p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 1)
        send(port, p.SetTelemetry(50, 0), 2)
        send(port, p.SetDuty(3, 0.8, 0.0), 3)
        frames = frames_of(port, 1.5)  # silent host: watchdog 500 ms
    finally:
        port.close()
    msgs = [f.msg for f in frames]
    stop = [i for i, m in enumerate(msgs) if isinstance(m, p.Event)
            and m.event == p.EventCode.HOST_TIMEOUT]  # fmt: skip
    assert stop, "no EVENT(HOST_TIMEOUT)"
    before = [m for m in msgs[: stop[0]] if isinstance(m, p.Telemetry)]
    after = [m for m in msgs[stop[0] :] if isinstance(m, p.Telemetry)]
    assert before and before[-1].duty0_q15 != 0
    assert after and all(t.duty0_q15 == 0 and t.flags & p.TelemetryFlag.HOST_TIMEOUT for t in after)
    t_set = next(m.t_us for m in msgs if isinstance(m, p.Telemetry) and m.duty0_q15)
    assert 0.45e6 < msgs[stop[0]].t_us - t_set < 0.6e6  # type: ignore[union-attr]


def test_emergency_stop_cuts_the_bridge_and_latches(elf: str) -> None:
    with Rig.open(url(elf)) as rig:
        rig.set_duty(d0=0.9)
        rig.sleep(0.05)
        dev = rig._port.link.device  # type: ignore[attr-defined]
        assert dev.motor_duty[0] > 0.8 and dev.avr.outputs()[0] & 0x10  # STBY high
        rig.estop()
        rig.sleep(0.01)
        assert dev.motor_duty == (0.0, 0.0) and not dev.avr.outputs()[0] & 0x10
        with pytest.raises(DeviceRefusedError, match="E_ESTOP_ACTIVE"):
            rig.set_duty(d0=0.5)
        rig.clear_estop()
        rig.set_duty(d0=0.5)
        rig.sleep(0.05)
        assert dev.motor_duty[0] > 0.4


def test_garbage_on_the_line_is_counted_and_survived(elf: str) -> None:
    port = serial.serial_for_url(url(elf), timeout=0.05)
    try:
        frames_of(port, 0.05)
        junk = bytes((i * 37 + 11) % 256 for i in range(40)) + b"\x00" + b"\x05\x01\x02\x00"
        port.write(junk)
        frames_of(port, 0.05)
        send(port, p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 1)
        send(port, p.SetTelemetry(100, 0), 2)
        frames = frames_of(port, 0.1)
    finally:
        port.close()
    replies = [f.msg for f in frames if isinstance(f.msg, p.HelloReply)]
    assert replies and replies[0].board == p.Board.UNO
    tel = [f.msg for f in frames if isinstance(f.msg, p.Telemetry)]
    assert tel and tel[-1].rx_errors >= 2


def test_lockstep_is_deterministic_and_instances_are_independent(elf: str) -> None:
    def session(port: serial.SerialBase) -> bytes:
        send(port, p.Hello(p.PROTOCOL_VERSION, p.SCHEMA_HASH), 1)
        send(port, p.SetTelemetry(100, 0), 2)
        send(port, p.SetDuty(3, -1.0, 0.6), 3)
        out = b""
        for _ in range(30):
            out += port.read(64)
        return out

    a = serial.serial_for_url(url(elf), timeout=0.01)
    b = serial.serial_for_url(url(elf), timeout=0.01)
    try:
        first = session(a)
        second = session(b)
    finally:
        a.close()
        b.close()
    assert len(first) > 200 and first == second


@pytest.fixture
def two_servers(elf: str) -> Iterator[list[str]]:
    procs = [
        subprocess.Popen(
            [*CLI, "sim", "--firmware", elf],
            stdout=subprocess.PIPE,
            stderr=subprocess.PIPE,
            text=True,
        )
        for _ in range(2)
    ]
    try:
        paths = []
        for proc in procs:
            assert proc.stdout is not None
            paths.append(proc.stdout.readline().strip())
        yield paths
    finally:
        for proc in procs:
            proc.terminate()
            try:
                proc.communicate(timeout=10)
            except subprocess.TimeoutExpired:
                proc.kill()
                proc.communicate()


@pytest.fixture
def busy_machine() -> Iterator[None]:
    """Every core busy (one spinning process per core) while the test runs: the simulators must
    hold up on a loaded machine, not only on an idle one."""
    spin = [sys.executable, "-c", "while True: pass"]
    hogs = [subprocess.Popen(spin) for _ in range(os.cpu_count() or 2)]
    try:
        yield
    finally:
        for hog in hogs:
            hog.kill()
            hog.wait()


@pytest.mark.skipif(sys.platform == "win32", reason="pseudo-terminals are POSIX")
def test_eccbridge_sim_serves_the_firmware_on_a_pty_twice_at_once(
    two_servers: list[str], busy_machine: None
) -> None:
    """Two firmware simulators on a machine with every core busy: each falls behind real time,
    lets its time slip (and says so on stderr) and answers."""
    assert all(path.startswith("/dev/") for path in two_servers), two_servers
    assert len(set(two_servers)) == 2
    for path in two_servers:
        with Rig.open(path, reset_wait_s=0.0) as rig:
            assert rig.info is not None and rig.info.board_name == "uno"
            assert rig.info.firmware == "0.1.0"
            rig.command(p.Stop())


def test_bad_firmware_path_is_a_one_line_error(tmp_path: Path) -> None:
    res = CliRunner().invoke(
        main, ["run", "--port", f"sim://?firmware={tmp_path}/none.elf", "--profile", "w0=duty:1@1s"]
    )
    assert res.exit_code == 2 and "firmware ELF not found" in res.stderr, res.stderr
    assert os.path.basename("none.elf") in res.stderr


def test_only_uno_elfs_are_accepted(tmp_path: Path, elf: str) -> None:
    from sim_backend.avr.device import check_uno_elf

    check_uno_elf(Path(elf))
    head = bytearray(Path(elf).read_bytes()[:52])
    head[36:40] = (6).to_bytes(4, "little")  # avr6: the Mega 2560
    mega = tmp_path / "mega.elf"
    mega.write_bytes(bytes(head))
    res = CliRunner().invoke(main, ["sim", "--firmware", str(mega)])
    assert res.exit_code == 2 and "not an ATmega328P" in res.stderr, res.stderr
