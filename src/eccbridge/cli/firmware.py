"""``eccbridge firmware build|upload|path``: the Arduino firmware, from any installed eccbridge."""

from __future__ import annotations

import click

from eccbridge.cli.common import OneLineCommand, fail, one_line_errors
from eccbridge.errors import UsageError

BOARD_OPTION = click.option(
    "--board",
    default="uno",
    show_default=True,
    type=click.Choice(["uno", "mega"]),
    help="Which board to build for.",
)
BAUD_OPTION = click.option(
    "--baud",
    type=click.IntRange(min=1200),
    default=None,
    help="Serial rate the firmware is built for (default: config.h's 115200).",
)
TOOLCHAIN_OPTION = click.option(
    "--toolchain",
    default="auto",
    show_default=True,
    type=click.Choice(["auto", "offline", "arduino-cli"]),
    help="offline: the sketch's Makefile with Debian's Arduino core; or arduino-cli.",
)


class OneLineGroup(OneLineCommand, click.Group):
    """A group whose bad options and unknown subcommands are one line and exit 2, as a
    :class:`OneLineCommand`'s are."""

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        try:
            return super().resolve_command(ctx, args)
        except click.UsageError as exc:
            fail(exc.format_message().replace("\n", " "), UsageError.exit_code)
            raise AssertionError("unreachable") from None


@click.group(cls=OneLineGroup)
def command() -> None:
    """Build the Arduino firmware and flash it onto the board."""


@command.command("build", cls=OneLineCommand)
@BOARD_OPTION
@BAUD_OPTION
@TOOLCHAIN_OPTION
@click.option(
    "-D",
    "defines",
    multiple=True,
    metavar="NAME[=VALUE]",
    help="A config.h option, e.g. -D ECCB_ENCODER_CPR=1200 (repeatable).",
)
@one_line_errors
def build_command(board: str, baud: int | None, toolchain: str, defines: tuple[str, ...]) -> None:
    """Build the firmware; prints its size and the path of the ELF and HEX."""
    from eccbridge import firmware

    click.echo(f"building the {board} firmware...", err=True)
    built = firmware.build(board, baud=baud, flags=[f"-D{d}" for d in defines], toolchain=toolchain)
    if built.report:
        click.echo(built.report, err=True)
    click.echo(f"elf {built.elf}")
    click.echo(f"hex {built.hex}")


@command.command("upload", cls=OneLineCommand)
@BOARD_OPTION
@BAUD_OPTION
@TOOLCHAIN_OPTION
@click.option(
    "--port", default=None, help="The board's port (default: $ECCBRIDGE_PORT, else auto)."
)
@click.option("--dry-run", is_flag=True, help="Build, then print the upload command instead.")
@one_line_errors
def upload_command(
    board: str, baud: int | None, toolchain: str, port: str | None, dry_run: bool
) -> None:
    """Build the firmware (if needed) and flash it with avrdude (or arduino-cli)."""
    from eccbridge import firmware
    from eccbridge.rig.discovery import resolve_port

    device = resolve_port(port)
    built = firmware.build(board, baud=baud, toolchain=toolchain)
    click.echo(f"flashing {built.hex.name} onto the {board} at {device}...", err=True)
    cmd = firmware.upload(built, board, device, dry_run=dry_run)
    if dry_run:
        click.echo(" ".join(cmd))
    else:
        click.echo(f"{device}: firmware flashed; check it with `eccbridge check {device}`")


@command.command("path", cls=OneLineCommand)
@BOARD_OPTION
@BAUD_OPTION
@one_line_errors
def path_command(board: str, baud: int | None) -> None:
    """Print the ELF of the current sources for BOARD, building it first if needed."""
    from eccbridge import firmware

    click.echo(firmware.build(board, baud=baud).elf)
