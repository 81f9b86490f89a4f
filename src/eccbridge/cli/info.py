"""``eccbridge info PORT``: open the rig, handshake, print what the device reports."""

from __future__ import annotations

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.output import json_option
from eccbridge.cli.rigopts import (
    PORT_HELP,
    baud_option,
    connect_options,
    device_report,
    open_rig,
    port_option,
)


@click.command(
    cls=OneLineCommand,
    help=f"Handshake with the rig on PORT and print its identity. PORT: {PORT_HELP}",
)
@port_option
@json_option
@baud_option
@connect_options
@one_line_errors
def command(port: str, baud: int, connect_timeout_s: float, reset_wait_s: float | None) -> None:
    """Print ``key: value`` lines of the HELLO_REPLY; the wheels are left as they were."""
    with open_rig(port, baud, connect_timeout_s, reset_wait_s, stop_on_open=False) as rig:
        assert rig.info is not None
        device_report(rig.info).emit()
