"""Wiring faults on the simulated devices: counts and duties as a miswired board sees them."""

from __future__ import annotations

import pytest

from eccbridge.errors import UsageError
from sim_backend.device.wiring import FAULTS, Wiring


def test_correct_wiring_passes_everything_through() -> None:
    w = Wiring.parse("")
    assert w.correct and w.describe() == ""
    assert w.counts_seen((123, -7)) == (123, -7)
    assert w.duties_applied((0.3, -0.5)) == (0.3, -0.5)


def test_each_fault_parses_and_describes_itself_back() -> None:
    for name in FAULTS:
        w = Wiring.parse(name)
        assert not w.correct and w.describe() == name
    both = Wiring.parse("swap_ab0, motors_swapped,STALL1")
    assert both.describe() == "swap_ab0,motors_swapped,stall1"
    with pytest.raises(UsageError, match="unknown wiring fault 'swap0'"):
        Wiring.parse("swap0")
    with pytest.raises(UsageError, match="both channels dead"):
        Wiring.parse("dead_a1,dead_b1")


def test_encoder_faults() -> None:
    assert Wiring.parse("swap_ab1").counts_seen((10, 20)) == (10, -20)
    assert Wiring.parse("encoders_swapped").counts_seen((10, 20)) == (20, 10)
    # A dead channel: the count flickers by one whatever the wheel does.
    dead = Wiring.parse("dead_b0")
    seen = {dead.counts_seen((c, 0))[0] for c in range(-40, 40)}
    assert seen == {0, -1}
    assert {Wiring.parse("dead_a0").counts_seen((c, 0))[0] for c in range(12)} == {0, 1}


def test_dead_channel_follows_the_x4_decoder_table() -> None:
    """Decode the edges of the live channel with the firmware's table and compare."""
    gray = [(0, 0), (0, 1), (1, 1), (1, 0)]  # count c has quadrature state gray[c % 4]
    step: dict[tuple[int, int], dict[tuple[int, int], int]] = {s: {} for s in gray}
    for i, s in enumerate(gray):
        step[s][gray[(i + 1) % 4]] = 1
        step[s][gray[(i - 1) % 4]] = -1
    for dead, keep in (("b", lambda s: (s[0], 0)), ("a", lambda s: (0, s[1]))):
        w = Wiring.parse(f"dead_{dead}0")
        decoded, prev = 0, keep(gray[0])
        for c in range(1, 50):
            cur = keep(gray[c % 4])
            if cur != prev:
                decoded += step[prev][cur]
            prev = cur
            assert decoded == w.counts_seen((c, 0))[0], (dead, c)


def test_motor_faults() -> None:
    assert Wiring.parse("motors_swapped").duties_applied((0.3, -0.5)) == (-0.5, 0.3)
    assert Wiring.parse("reverse_motor0").duties_applied((0.3, -0.5)) == (-0.3, -0.5)
    assert Wiring.parse("stall1").duties_applied((0.3, -0.5)) == (0.3, 0.0)


def test_the_sim_url_takes_wiring_faults() -> None:
    from sim_backend.transports.options import parse_url

    assert parse_url("sim://?wiring=swap_ab0,stall1").wiring == Wiring.parse("stall1,swap_ab0")
    with pytest.raises(UsageError, match="unknown wiring fault"):
        parse_url("sim://?wiring=bogus")
