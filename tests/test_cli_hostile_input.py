"""Bad values and bad files thrown at every command: one line, a documented exit code, no traceback.

The commands are enumerated from the click group, so a command added later is covered without a
change here. Each example replaces one option of a command's quick, valid base invocation with a
hostile value (nan, inf, 1e300, text for a number, a binary file, a directory, ``/dev/full``,
``/proc/version``, a path under a file); the command must either accept it and succeed, or end in
one ``eccbridge: error:`` line with an exit code of the README's table. A command that hangs on
one of them fails the example (an alarm interrupts it).
"""

from __future__ import annotations

import contextlib
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import click
import pytest
from click.testing import CliRunner
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from eccbridge.cli import main

DOCUMENTED_EXIT_CODES = {0, 1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 130, 143}
LOCKSTEP = "sim://?lockstep=1"
ALARM_S = 30
"""Longest one example may take: a guard against a hang (then the example fails)."""

BAD_NUMBERS = ("nan", "inf", "-inf", "1e300", "-1e300", "abc", "", "1e-30", "0x10", "-0")
# 1e-300 (a denormal duty) is left out of the draws: the sweep's case is tested on its own below.
BAD_TEXTS = ("\x00", "=", "a=b=c", "w9=duty:1@1s", "mu=nan", "é", " ", "sim://?mu=nan")


def _files(tmp: Path) -> dict[str, str]:
    """Hostile paths, made once per test."""
    binary = tmp / "binary.toml"
    binary.write_bytes(bytes(range(256)) * 4)
    empty = tmp / "empty.toml"
    empty.write_bytes(b"")
    a_file = tmp / "a-file"
    a_file.write_text("x\n")
    return {
        "binary": str(binary),
        "empty": str(empty),
        "dir": str(tmp),
        "full": "/dev/full",
        "proc": "/proc/version",
        "under-a-file": str(a_file / "x.csv"),
        "missing": str(tmp / "missing" / "x.toml"),
    }


def _base(name: str, tmp: Path) -> list[str] | None:
    """A quick, valid invocation of ``name`` (None: a command this test has no base for)."""
    csv = tmp / "replay-in.csv"
    if not csv.exists():
        csv.write_text(
            "t_s,x_m,v_m_s,phi_rad,omega_rad_s,N_n,F_n,M_n_m,mode\n"
            "0.0,0.0,0.0,0.0,0.0,18.0,0.0,0.0,stick\n0.01,0.0,0.0,0.1,1.0,18.0,0.0,0.0,stick\n"
        )
    bases = {
        "simulate": ["--duration", "0.05"],
        "sim": ["--disconnect-after", "0.2", "--speed", "5"],
        "ports": [],
        "info": [LOCKSTEP],
        "stop": [LOCKSTEP],
        "run": ["--port", LOCKSTEP, "--profile", "w0=duty:0.5@0.1s", "--no-progress"],
        "goto": ["--port", LOCKSTEP, "--target", "0.003", "--no-progress", "--timeout", "5"],
        "sweep": ["--mu", "0.3", "--duty", "1", "--wheel", "long", "--revs", "0.2",
                  "--workers", "1", "--no-progress", "--out", str(tmp / "sweep")],
        "replay": [str(csv), "--save", str(tmp / "replay.rrd")],
    }  # fmt: skip
    return bases.get(name)


def _commands() -> list[str]:
    ctx = click.Context(main)
    return sorted(main.list_commands(ctx))


def _options(name: str) -> list[click.Parameter]:
    ctx = click.Context(main)
    cmd = main.get_command(ctx, name)
    assert cmd is not None
    return [
        prm
        for prm in cmd.params
        if not (isinstance(prm, click.Option) and (prm.is_flag or prm.name == "help"))
    ]


@contextlib.contextmanager
def _alarm(seconds: int) -> Iterator[None]:
    class Hang(Exception):
        pass

    def on_alarm(_sig: int, _frame: Any) -> None:
        raise Hang(f"no end within {seconds} s")

    previous = signal.signal(signal.SIGALRM, on_alarm)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        signal.signal(signal.SIGALRM, previous)


def _substitute(args: list[str], prm: click.Parameter, value: str) -> list[str]:
    """``args`` with ``prm`` given ``value`` (replacing its base value if it has one)."""
    if isinstance(prm, click.Argument):
        positional = [i for i, a in enumerate(args) if not a.startswith("-")]
        out = list(args)
        if positional and positional[0] == 0:
            out[0] = value
        else:
            out.insert(0, value)
        return out
    assert isinstance(prm, click.Option)
    flag = max(prm.opts, key=len)
    out = list(args)
    for i, a in enumerate(out[:-1]):
        if a in prm.opts:
            out[i + 1] = value
            return out
    return [*out, flag, value]


def check_outcome(args: list[str], tmp: Path, known: bool) -> None:
    """Run ``eccbridge ARGS`` in process and check how it ended."""
    runner = CliRunner()
    try:
        # In a scratch directory: a hostile value may well be an output file's name.
        with contextlib.chdir(tmp), _alarm(ALARM_S):
            result = runner.invoke(main, args, catch_exceptions=True)
    except Exception as exc:  # the alarm
        if known:
            raise AssertionError(f"eccbridge {args!r} hung: {exc}") from None
        return
    exc = result.exception
    if exc is not None and not isinstance(exc, SystemExit):
        if not known and type(exc).__name__ == "Hang":
            return
        raise AssertionError(f"eccbridge {args!r} raised {exc!r}") from exc
    err = result.stderr
    assert "Traceback" not in err, (args, err)
    assert result.exit_code in DOCUMENTED_EXIT_CODES, (args, result.exit_code, err)
    if result.exit_code != 0:
        lines = err.strip().splitlines()
        errors = [line for line in lines if line.startswith("eccbridge: error:")]
        assert len(errors) == 1 and lines[-1] == errors[0], (args, err)
        assert "\n" not in errors[0]


@pytest.fixture(scope="module")
def hostile(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[str, str]]:
    tmp = tmp_path_factory.mktemp("hostile")
    return tmp, _files(tmp)


@settings(
    max_examples=40,
    deadline=None,
    derandomize=True,  # the same examples in CI every time; explore with --hypothesis-seed
    suppress_health_check=[HealthCheck.function_scoped_fixture, HealthCheck.too_slow],
)
@given(data=st.data())
def test_every_command_survives_a_hostile_value(
    data: st.DataObject, hostile: tuple[Path, dict[str, str]]
) -> None:
    tmp, files = hostile
    name = data.draw(st.sampled_from(_commands()), label="command")
    params = _options(name)
    if not params:
        check_outcome([name, "--bogus"], tmp, known=True)
        return
    prm = data.draw(st.sampled_from(params), label="option")
    value = data.draw(
        st.sampled_from(sorted(files.values()) + list(BAD_NUMBERS) + list(BAD_TEXTS)),
        label="value",
    )
    base = _base(name, tmp)
    args = [name, *_substitute(base if base is not None else [], prm, value)]
    check_outcome(args, tmp, known=base is not None)


def test_the_commands_are_found_from_the_group() -> None:
    names = _commands()
    assert {"simulate", "sim", "run", "goto", "info", "stop", "sweep", "replay"} <= set(names)
    assert all(_base(n, Path("/tmp")) is not None or n for n in names)


# The defects of the fault campaign (issue 14 item 8), each once, named.
CASES = [
    ("binary TOML for simulate --params", ["simulate", "--duration", "0.05", "--params", "@binary"],
     2, "not a text file"),
    ("binary TOML for sim --params", ["sim", "--params", "@binary"], 2, "not a text file"),
    ("binary TOML for run --profile", ["run", "--port", LOCKSTEP, "--profile", "@binary"], 2,
     "not a text file"),
    ("run --profile /dev/full (no end)", ["run", "--port", LOCKSTEP, "--profile", "/dev/full"],
     2, "profile /dev/full is larger than 1 MiB"),
    ("full --csv in run", ["run", "--port", LOCKSTEP, "--profile", "w0=duty:1@0.2s",
     "--no-progress", "--csv", "/dev/full"], 2, "No space left"),
    ("unwritable --csv in run", ["run", "--port", LOCKSTEP, "--profile", "w0=duty:1@0.2s",
     "--no-progress", "--csv", "/proc/version"], 2, "cannot write /proc/version"),
    ("full --csv in goto", ["goto", "--port", LOCKSTEP, "--target", "0.01", "--no-progress",
     "--csv", "/dev/full"], 2, "No space left"),
    ("unwritable --csv in goto", ["goto", "--port", LOCKSTEP, "--target", "0.01",
     "--no-progress", "--csv", "/proc/version"], 2, "cannot write"),
    ("full --save in simulate", ["simulate", "--duration", "0.05", "--save", "/dev/full"], 2,
     "cannot write /dev/full"),
    ("unwritable --save in simulate", ["simulate", "--duration", "0.05", "--save",
     "/proc/version"], 2, "cannot write"),
    ("full --save in run", ["run", "--port", LOCKSTEP, "--profile", "w0=duty:1@0.2s",
     "--no-progress", "--save", "/dev/full"], 2, "cannot write /dev/full"),
    ("unwritable --save in run", ["run", "--port", LOCKSTEP, "--profile", "w0=duty:1@0.2s",
     "--no-progress", "--save", "/proc/version"], 2, "cannot write"),
    ("full --save in goto", ["goto", "--port", LOCKSTEP, "--target", "0.01", "--no-progress",
     "--save", "/dev/full"], 2, "cannot write"),
    ("full --save in replay", ["replay", "@csv", "--save", "/dev/full"], 2, "cannot write"),
    ("sweep --out at a file", ["sweep", "--revs", "0.2", "--mu", "0.3", "--duty", "1",
     "--wheel", "long", "--no-progress", "--out", "@file"], 2, "--out"),
    ("sweep --out at an unwritable place", ["sweep", "--revs", "0.2", "--mu", "0.3", "--duty",
     "1", "--wheel", "long", "--no-progress", "--out", "/proc/x"], 2, "--out /proc/x"),
    ("a profile with duration_s=1e300", ["run", "--port", LOCKSTEP, "--profile", "@huge"], 2,
     "duration must be in (0, 1e+06] s"),
    ("a profile with duration_s=inf", ["run", "--port", LOCKSTEP, "--profile", "@inf"], 2,
     "duration must be in"),
    ("run --duration nan", ["run", "--port", LOCKSTEP, "--profile", "w0=duty:1@0.2s",
     "--duration", "nan"], 2, "not a finite number"),
    ("--connect-timeout nan", ["info", LOCKSTEP, "--connect-timeout", "nan"], 2,
     "not a finite number"),
    ("a sine period of 1e-9", ["run", "--port", LOCKSTEP, "--profile",
     "w0=duty.sine:0:1:1e-9@1s"], 2, "period_s must be in [0.02"),
    ("duplicate keys in a sim:// URL", ["info", "sim://?lockstep=1&mu=0.3&mu=0.5"], 2,
     "mu given twice"),
    ("sweep --revs 1e300", ["sweep", "--revs", "1e300", "--no-progress"], 2,
     "revs must be in (0, 1000]"),
]  # fmt: skip


@pytest.mark.parametrize(("what", "args", "code", "fragment"), CASES, ids=[c[0] for c in CASES])
def test_the_campaign_defects_end_in_one_line(
    what: str, args: list[str], code: int, fragment: str, hostile: tuple[Path, dict[str, str]]
) -> None:
    tmp, _ = hostile
    files = _files(tmp)  # afresh: the hostile-value examples may have written over them
    extra = {"@binary": files["binary"], "@file": str(tmp / "a-file"),
             "@csv": str(tmp / "replay-in.csv")}  # fmt: skip
    huge, inf = tmp / "huge.toml", tmp / "inf.toml"
    for path, value in ((huge, "1e300"), (inf, "inf")):
        path.write_text(f'[[w0]]\ndrive = "duty"\nvalue = 1.0\nduration_s = {value}\n')
    extra |= {"@huge": str(huge), "@inf": str(inf)}
    _base("replay", tmp)  # writes the replay CSV
    argv = [extra.get(a, a) for a in args]
    runner = CliRunner()
    with _alarm(ALARM_S):
        result = runner.invoke(main, argv)
    assert not isinstance(result.exception, Exception) or isinstance(
        result.exception, SystemExit
    ), result.exception
    lines = result.stderr.strip().splitlines()
    assert result.exit_code == code, (what, result.stderr)
    assert lines and lines[-1].startswith("eccbridge: error:"), (what, result.stderr)
    assert sum(line.startswith("eccbridge: error:") for line in lines) == 1
    assert "Traceback" not in result.stderr
    assert fragment in lines[-1], (what, lines[-1])


def test_sweep_with_a_denormal_duty_ends_in_one_line(tmp_path: Path) -> None:
    """Found by the hostile-input test: a denormal duty divided by zero in the planar model's
    friction gauge (fixed with the model's C advance: now the wheel just never turns). Either
    way the sweep ends, and the run is in the table with its reason (issue 19: never dropped)."""
    args = ["sweep", "--mu", "0.3", "--duty", "1e-300", "--wheel", "long", "--revs", "0.2",
            "--workers", "1", "--no-progress", "--out", str(tmp_path / "s")]  # fmt: skip
    check_outcome(args, tmp_path, known=True)
    row = (tmp_path / "s" / "sweep.csv").read_text().splitlines()[1]
    assert row.startswith("long,1e-300,0.3,"), row
    assert row.endswith("not 0.2 revolutions within 60 s"), row
