"""``eccbridge ports``: the machine's serial ports, with USB ids and a mark on likely boards."""

from __future__ import annotations

import json

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.rig.discovery import PortEntry, list_ports

HEADER = ("", "DEVICE", "VID:PID", "SERIAL", "DESCRIPTION")


def table(entries: list[PortEntry]) -> list[str]:
    """Aligned rows under a header; ``*`` marks a likely board (its kind after the description)."""
    rows = [HEADER] + [
        (
            "*" if e.board else "",
            e.device,
            e.vid_pid,
            e.serial_number or "-",
            e.description + (f" [{e.board}]" if e.board else ""),
        )
        for e in entries
    ]
    widths = [max(len(r[i]) for r in rows) for i in range(len(HEADER) - 1)]
    return [
        "  ".join(cell.ljust(w) for cell, w in zip(r[:-1], widths, strict=True)) + "  " + r[-1]
        for r in rows
    ]


@click.command(cls=OneLineCommand)
@click.option("--json", "as_json", is_flag=True, help="One JSON document on stdout.")
@one_line_errors
def command(as_json: bool) -> None:
    """List serial ports: device, USB VID:PID, serial number, description; * marks likely boards
    (Arduino's own ids, CH340, FTDI and CP210x clones), which `--port auto` chooses from."""
    entries = list_ports()
    if as_json:
        click.echo(json.dumps({"ports": [e.as_dict() for e in entries]}, indent=2))
        return
    if not entries:
        click.echo("no serial ports found", err=True)
        return
    for line in table(entries):
        click.echo(line.rstrip())
    if not any(e.board for e in entries):
        click.echo("no likely board among them (see docs/bringup.md)", err=True)
