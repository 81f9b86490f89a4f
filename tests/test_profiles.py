"""Profiles: parsing (TOML and inline), validation messages, device tables, running on sim://."""

from __future__ import annotations

import itertools
import math
from pathlib import Path

import pytest

from eccbridge import profiles
from eccbridge import protocol as p
from eccbridge.errors import UsageError
from eccbridge.profiles import Segment, compile_segment, load, parse_inline
from eccbridge.rig import Rig

EXAMPLES = Path(__file__).resolve().parents[1] / "examples" / "profiles"


def test_inline_forms_round_trip() -> None:
    text = (
        "w0=speed.ramp:0:13@2s+speed:13@5s+speed.phase:13.1:3:90:12@11rev;"
        "w1=duty.square:0:0.8:2@10s+duty.sine:0.6:0.3:0.5@250ms+speed.trapezoid:13:1:3:1"
    )
    prof = parse_inline(text)
    assert [s.kind for s in prof.wheels[0]] == ["ramp", "constant", "phase"]
    assert [s.kind for s in prof.wheels[1]] == ["square", "sine", "trapezoid"]
    assert prof.wheels[0][2].revolutions == 11
    assert prof.wheels[1][1].duration_s == pytest.approx(0.25)
    assert parse_inline(prof.inline()) == prof


@pytest.mark.parametrize(
    ("spec", "message"),
    [
        ("w0=speed:45@2s", "over the motor's limit of 40 rad/s"),
        ("w0=duty:1.2@2s", "over the motor's limit of 1"),
        ("w0=speed:10@-2s", "duration must be in"),
        ("w0=speed:10", "exactly one of duration_s and revolutions"),
        ("w0=speed.wobble:1@1s", "unknown kind 'wobble'"),
        ("w0=torque:1@1s", "start with duty or speed"),
        ("w2=duty:1@1s", "expected w0=... or w1="),
        ("w0=duty:x@1s", "value must be a number"),
        ("w0=duty:1@3h", "bad duration '3h'"),
        ("w0=speed.trapezoid:13:-1:3:1", "rise_s must be in"),
        ("w0=duty.sine:0:0.5:0@1s", "period_s must be in"),
        ("w0=speed.phase:30:15@1rev", "reaches 45 rad/s"),
    ],
)
def test_inline_errors_are_clear(spec: str, message: str) -> None:
    with pytest.raises(UsageError, match=message):
        parse_inline(spec)


def test_empty_profiles_are_refused(tmp_path: Path) -> None:
    with pytest.raises(UsageError, match="empty"):
        parse_inline(";")
    f = tmp_path / "empty.toml"
    f.write_text('name = "nothing"\n')
    with pytest.raises(UsageError, match="'nothing' is empty"):
        load(str(f))


def test_toml_errors_name_file_and_key(tmp_path: Path) -> None:
    f = tmp_path / "bad.toml"
    f.write_text('[[w0]]\nkind = "constant"\ndrive = "duty"\nvalue = 0.5\nduraton_s = 3\n')
    with pytest.raises(UsageError, match="w0 segment 1: unknown key 'duraton_s'"):
        load(str(f))
    f.write_text("[[w0]\n")
    with pytest.raises(UsageError, match="not valid TOML"):
        load(str(f))
    f.write_text('colour = "red"\n[[w0]]\ndrive = "duty"\nvalue = 1\nduration_s = 1\n')
    with pytest.raises(UsageError, match="unknown key 'colour'"):
        load(str(f))
    with pytest.raises(UsageError, match="no such file"):
        load("nothing-here")


@pytest.mark.parametrize(
    ("name", "wheel", "sign"), [("forth", 0, -1), ("back", 0, 1), ("rotate", 1, 1)]
)
def test_paper_examples(name: str, wheel: int, sign: int) -> None:
    prof = load(str(EXAMPLES / f"{name}.toml"))
    (seg,) = prof.wheels[wheel]
    assert not prof.wheels[1 - wheel]
    assert (seg.kind, seg.drive, seg.revolutions) == ("constant", "duty", 11)
    assert seg.params["value"] == sign * 1.0
    # 11 revolutions at about 125 rpm: about 5.3 s
    assert 4.5 < prof.expected_s() < 6.5


def test_tables_follow_the_spec() -> None:
    phase = compile_segment(parse_inline("w0=speed.phase:13:3@2rev").wheels[0][0], 24, hold=False)
    assert phase.kind == p.ProfileKind.SPEED_ANGLE
    xs = [x for x, _ in phase.points]
    assert xs[0] == 0 and all(b > a for a, b in itertools.pairwise(xs)) and xs[-1] < 2 * math.pi
    assert phase.points[0][1] == pytest.approx(16.0) and phase.duration_s > 0
    sine = compile_segment(parse_inline("w0=duty.sine:0.5:0.2:0.4@3s").wheels[0][0], 10, hold=True)
    assert sine.kind == p.ProfileKind.DUTY_TIME and len(sine.points) == 10
    assert sine.options == p.ProfileOption.REPEAT | p.ProfileOption.HOLD
    assert sine.points[-1][0] == pytest.approx(0.4) and sine.duration_s == 3
    few = compile_segment(parse_inline("w0=speed.phase:13:3:0:48@1rev").wheels[0][0], 6, hold=False)
    assert len(few.points) == 6  # adapted to the device's max_profile_points
    msgs = few.messages(0)
    assert isinstance(msgs[0], p.ProfileBegin) and msgs[0].n_points == 6
    assert [type(m) for m in msgs[1:]] == [p.ProfileData]
    trapezoid = {"peak": 10.0, "rise_s": 0.0, "hold_s": 1.0, "fall_s": 1.0}
    trap = compile_segment(Segment("trapezoid", "speed", trapezoid), 24, hold=False)
    assert [x for x, _ in trap.points] == [0.0, 1.0, 2.0]


def test_a_sequence_runs_on_the_simulated_rig() -> None:
    prof = parse_inline("w0=speed:10@0.5s+speed.phase:12:2@2rev;w1=duty.square:0:0.4:0.5@1s")
    seen: list[profiles.ProfileProgress] = []
    with Rig.open("sim://?lockstep=1") as rig:
        rig.set_telemetry(100)
        final = profiles.run_profile(rig, prof, on_progress=seen.append)
        assert rig.latest is not None
        # 2 counted revolutions after at most 0.5 s at <= 10 rad/s (0.8 rev)
        assert 2.0 < final.revolutions[0] < 2.0 + 0.5 * 10 / (2 * math.pi)
        assert final.elapsed_s > 1.0
    assert seen and seen[-1] == final
    assert [s.elapsed_s for s in seen] == sorted(s.elapsed_s for s in seen)
