"""``eccbridge sim``: serve the simulated rig on a pseudo-terminal (and optionally TCP).

The first line on standard output is the device path (flushed at once, so a script can read it
and open the port); with ``--tcp`` the second is the URL to open: ``socket://HOST:PORT`` on
loopback, ``simtcp://HOST:PORT?token=...`` when a token is needed (beyond loopback, or
``--token``). One TCP client controls the rig at a time (``docs/simulator.md``). The server runs
in real time (``--speed`` F times faster) until SIGINT or SIGTERM and then exits 0. Every option
has the name of the corresponding ``sim://`` URL option (``docs/simulator.md``); bad input of any
kind is one line ``eccbridge: error: ...`` and exit code 2.
"""

from __future__ import annotations

import signal
import sys
from pathlib import Path
from types import FrameType
from typing import Any

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.values import FRICTION, PARAM, overrides_of
from eccbridge.errors import UsageError


def _notice(text: str) -> None:
    click.echo(text, err=True)


def _parse_tcp(text: str) -> tuple[str, int]:
    host, sep, port = text.rpartition(":")
    if not sep:
        host, port = "127.0.0.1", text
    try:
        number = int(port)
    except ValueError:
        raise UsageError(f"--tcp wants HOST:PORT or PORT, got {text!r}") from None
    if not 0 <= number <= 65535:
        raise UsageError(f"--tcp port must be in 0..65535, got {number}")
    return host or "127.0.0.1", number


# (option, URL name, metavar, help)
_VALUE_OPTIONS = (
    ("--speed", "speed", "F", "Run F times faster than real time [1]."),
    ("--baud", "baud", "B", "Line rate the virtual firmware was built for [115200]."),
    ("--reset-delay", "reset_delay_s", "S", "Reboot when a client opens the port, silent S s."),
    ("--corrupt-rate", "corrupt_rate", "P", "Corrupt each byte with probability P."),
    ("--drop-rate", "drop_rate", "P", "Lose each byte with probability P."),
    ("--latency", "latency_s", "S", "Delay every byte by S seconds, each way."),
    ("--disconnect-after", "disconnect_after_s", "S", "Pull the cable after S seconds."),
    ("--rx-drain-ms", "rx_drain_ms", "MS", "Empty the 64-byte receive buffer only every MS."),
    ("--fault-dir", "fault_dir", "DIR", "Corrupt/drop: both, to_device or to_host [both]."),
    ("--seed", "seed", "N", "Seed of the fault generator [0]."),
    ("--firmware", "firmware", "PATH.elf", "Run this firmware ELF in simavr (lockstep physics)."),
    ("--eeprom", "eeprom", "FILE", "Keep the board's EEPROM (its settings) in FILE, 1024 bytes."),
    (
        "--model",
        "model",
        "NAME",
        "Body physics: planar (both wheels move the body) or line (the paper's 1-D model, "
        "wheel 1 on a fixed axle) [planar].",
    ),
    (
        "--wiring",
        "wiring",
        "FAULTS",
        "Miswire on purpose: swap_ab0, dead_b1, motors_swapped, "
        "reverse_motor0, stall1... comma-separated (what `eccbridge check` finds).",
    ),
)


def _options(func: Any) -> Any:
    for opt, name, metavar, help_text in reversed(_VALUE_OPTIONS):
        func = click.option(opt, name, type=str, default=None, metavar=metavar, help=help_text)(
            func
        )
    return func


@click.command(cls=OneLineCommand)
@click.option(
    "--tcp",
    "tcp",
    default=None,
    metavar="[HOST:]PORT",
    help="Also serve on TCP (host 127.0.0.1 unless given; port 0 picks one).",
)
@click.option(
    "--token",
    default=None,
    metavar="T",
    help="TCP clients must give this token (simtcp://HOST:PORT?token=T); one is made up when "
    "--tcp binds beyond loopback.",
)
@click.option(
    "--mu", type=FRICTION, default=None, metavar="X|SURFACE",
    help="Friction coefficient, or a surface of the library (glass, ...) [Table 3: 0.3].",
)  # fmt: skip
@click.option(
    "--param",
    "params",
    type=PARAM,
    multiple=True,
    metavar="NAME=VALUE",
    help="Override one parameter of the --model (repeatable), e.g. --param cy_m=0.01.",
)
@click.option(
    "--params",
    "params_file",
    default=None,
    metavar="FILE.toml",
    type=click.Path(dir_okay=False, path_type=Path),
    help="TOML file of the --model's parameters (NAME = number), applied before --param.",
)
@_options
@one_line_errors
def command(
    tcp: str | None,
    token: str | None,
    mu: float | None,
    params: tuple[tuple[str, float], ...],
    params_file: Path | None,
    **values: str | None,
) -> None:
    """Serve the simulated rig on a pseudo-terminal until interrupted.

    Prints the device path first (then the TCP URL with --tcp). Open it with any serial program,
    e.g. pyserial or picocom, like the Arduino's port.
    """
    from sim_backend.transports.options import MODEL_NAMES, from_items
    from sim_backend.transports.server import SimServer

    items: list[tuple[str, str]] = [(k, v) for k, v in values.items() if v is not None]
    for name, _value in params:
        if name not in MODEL_NAMES:
            raise UsageError(f"unknown parameter {name!r} (known: {', '.join(MODEL_NAMES)})")
    options = from_items(
        items,
        allow_lockstep=False,
        param_file=params_file,
        overrides=overrides_of(params, mu),
        where="eccbridge sim",
    )
    address = _parse_tcp(tcp) if tcp is not None else None

    try:
        server = SimServer(options, tcp=address, token=token, on_notice=_notice)
    except OSError as exc:
        raise UsageError(f"cannot serve: {exc.strerror or exc}") from None
    previous: dict[signal.Signals, Any] = {}

    def on_signal(signum: int, frame: FrameType | None) -> None:
        server.stop()

    try:
        for sig in (signal.SIGINT, signal.SIGTERM):
            previous[sig] = signal.signal(sig, on_signal)
        click.echo(server.path)
        if server.tcp_url is not None:
            click.echo(server.tcp_url)
        sys.stdout.flush()
        click.echo(
            f"eccbridge sim: serving the simulated rig on {server.path} at {options.baud} baud, "
            f"speed x{options.speed:g}, model {options.model.name} (Ctrl-C to stop)",
            err=True,
        )
        reason = server.serve()
        if reason == "disconnected":
            click.echo(
                f"eccbridge sim: disconnected after {options.faults.disconnect_after_s:g} s "
                "(fault option)",
                err=True,
            )
    finally:
        server.close()
        for sig, handler in previous.items():
            signal.signal(sig, handler)
