"""``eccbridge stop PORT``: stop both wheels of the rig on PORT (and report it)."""

from __future__ import annotations

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.rigopts import PORT_HELP, baud_option, connect_options, open_rig, port_option


@click.command(cls=OneLineCommand, help=f"Stop both wheels of the rig on PORT. PORT: {PORT_HELP}")
@port_option
@baud_option
@connect_options
@click.option("--estop", is_flag=True, help="Latch the emergency stop too (clear with a new run).")
@one_line_errors
def command(
    port: str, baud: int, connect_timeout_s: float, reset_wait_s: float | None, estop: bool
) -> None:
    """STOP (acknowledged by the device), optionally ESTOP; exit 0 only once it was accepted."""
    with open_rig(port, baud, connect_timeout_s, reset_wait_s, stop_on_open=False) as rig:
        rig.stop()
        if estop:
            rig.estop()
    click.echo(f"{port}: wheels stopped" + (", emergency stop latched" if estop else ""))
