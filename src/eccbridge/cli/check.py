"""``eccbridge check PORT``: the bring-up check of a rig's wiring, telemetry and watchdog."""

from __future__ import annotations

import json

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.rigopts import PORT_HELP, baud_option, connect_options, open_rig
from eccbridge.errors import EccbridgeError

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
@click.argument("port")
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
    "--fix", is_flag=True, help="Write the polarity settings the check finds to the board."
)
@click.option("--json", "as_json", is_flag=True, help="The items as one JSON document on stdout.")
@one_line_errors
def command(
    port: str,
    baud: int,
    connect_timeout_s: float,
    reset_wait_s: float | None,
    duty: float,
    fix: bool,
    as_json: bool,
) -> None:
    """A line per item: PASS, WARN or FAIL, what was seen and what to do; exit 8 on a FAIL."""
    from eccbridge.bringup.check import CheckSettings, apply_fixes, run_check

    with open_rig(port, baud, connect_timeout_s, reset_wait_s) as rig:
        result = run_check(
            rig,
            CheckSettings(duty=duty),
            progress=None if as_json else lambda m: click.echo(f"... {m}", err=True),
        )
        fixed = False
        if fix and result.fixes:
            fixed = apply_fixes(rig, result.fixes)
    if as_json:
        click.echo(
            json.dumps(
                {
                    "port": port,
                    "passed": result.passed,
                    "fixes": result.fixes,
                    "fixed": fixed,
                    "items": [
                        {"name": i.name, "status": i.status, "detail": i.detail, "advice": i.advice}
                        for i in result.items
                    ],
                },
                indent=2,
            )
        )
    else:
        for item in result.items:
            click.echo(item.line())
        if result.fixes:
            settings = " ".join(f"{k}={v}" for k, v in result.fixes.items())
            click.echo(
                f"{'wrote' if fixed else 'fix with --fix, or `eccbridge config PORT set'} "
                f"{settings}{'' if fixed else '`'}"
            )
    if not result.passed and not (fixed and _only_polarity_failed(result)):
        raise CheckFailed(f"{port}: the check found faults (see the FAIL lines)")


def _only_polarity_failed(result: object) -> bool:
    from eccbridge.bringup.check import CheckResult

    assert isinstance(result, CheckResult)
    return all(i.status != "fail" or "direction" in i.name for i in result.items)
