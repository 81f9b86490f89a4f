"""``eccbridge check PORT``: the bring-up check of a rig's wiring, telemetry and watchdog."""

from __future__ import annotations

import json
from typing import TYPE_CHECKING

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.rigopts import (
    PORT_HELP,
    baud_option,
    connect_options,
    open_rig,
    port_argument,
)
from eccbridge.errors import EccbridgeError

if TYPE_CHECKING:
    from eccbridge.bringup.check import Item

EXIT_CHECK_FAILED = 8
"""Exit code when the check ran and found a fault (README's exit-code table)."""


class CheckFailed(EccbridgeError):
    """The check found at least one fault; the items say which and what to do."""

    exit_code = EXIT_CHECK_FAILED


@click.command(
    cls=OneLineCommand,
    help="Check a rig's wiring and firmware: drive each wheel briefly both ways at low duty, "
    "then check the telemetry rate and the host watchdog. Run it with the rig lifted the first "
    f"time. PORT: {PORT_HELP}",
)
@port_argument
@baud_option
@connect_options
@click.option(
    "--duty",
    type=click.FloatRange(0.05, 0.6),
    default=0.3,
    show_default=True,
    help="Duty of the test drives (low: the eccentrics only swing out).",
)
@click.option(
    "--fix",
    is_flag=True,
    help="Write the polarity settings the check finds to the board, then check again.",
)
@click.option("--json", "as_json", is_flag=True, help="The items as one JSON document on stdout.")
@one_line_errors
def command(
    port: str | None,
    baud: int,
    connect_timeout_s: float,
    reset_wait_s: float | None,
    duty: float,
    fix: bool,
    as_json: bool,
) -> None:
    """A line per item: PASS, WARN or FAIL, what was seen and what to do; exit 8 on a FAIL.

    With ``--fix``, the polarity settings found are written to the board and the check runs
    again on the fixed rig: its verdict is the command's.
    """
    from eccbridge.bringup.check import CheckSettings, apply_fixes, run_check

    settings = CheckSettings(duty=duty)
    progress = None if as_json else lambda m: click.echo(f"... {m}", err=True)
    with open_rig(port, baud, connect_timeout_s, reset_wait_s) as rig:
        port = rig.port_name
        result = run_check(rig, settings, progress)
        first, written = result, {}
        if fix and result.fixes:
            apply_fixes(rig, result.fixes)
            written = dict(result.fixes)
            if progress is not None:
                progress(f"wrote {_assignments(written)}; checking again")
            result = run_check(rig, settings, progress)
    if as_json:
        click.echo(
            json.dumps(
                {
                    "port": port,
                    "passed": result.passed,
                    "fixes": first.fixes,
                    "written": written,
                    "items": [_item_doc(i) for i in result.items],
                    "before_fix": [_item_doc(i) for i in first.items] if written else None,
                },
                indent=2,
            )
        )
    else:
        if written:
            for item in first.items:
                if item.status == "fail":
                    click.echo(item.line())
            click.echo(f"wrote {_assignments(written)} to the board; the check again:")
        for item in result.items:
            click.echo(item.line())
        if result.fixes:
            click.echo(
                f"fix with --fix, or `eccbridge config {port} set {_assignments(result.fixes)}`"
            )
    if not result.passed:
        raise CheckFailed(f"{port}: the check found faults (see the FAIL lines)")


def _assignments(settings: dict[str, int]) -> str:
    """``enc0_reverse=1 motor1_reverse=0``: as ``eccbridge config PORT set`` takes them."""
    return " ".join(f"{k}={v}" for k, v in settings.items())


def _item_doc(item: Item) -> dict[str, str]:
    return {"name": item.name, "status": item.status, "detail": item.detail, "advice": item.advice}
