"""The ``eccbridge`` command line.

The group loads each subcommand's module only when that command runs, so that ``eccbridge --help``
stays fast and the host package never imports ``sim_backend`` unless a simulation command is used.
Each subcommand lives in its own module here and exposes a click command named ``command``
(a :class:`~eccbridge.cli.common.OneLineCommand`); register it with one line in
:data:`SUBCOMMANDS`.

The group itself: ``-h``/``--help``, ``-V``/``--version``, ``-v``/``-q`` (they add to the
command's), ``--config FILE`` (defaults, :mod:`eccbridge.cli.configfile`); a usage error here
(an unknown command or option) is one ``eccbridge: error:`` line and exit 2, as everywhere. Shell
completion is click's: ``eval "$(_ECCBRIDGE_COMPLETE=bash_source eccbridge)"`` (README).
"""

from __future__ import annotations

import importlib
from pathlib import Path

import click

from eccbridge import __version__
from eccbridge.cli import configfile, logs
from eccbridge.cli.common import (
    CONTEXT_SETTINGS,
    VERBOSITY_META,
    OneLineParsing,
    fail,
    one_line_errors,
    usage_message,
)
from eccbridge.errors import UsageError

# command name -> (module under eccbridge.cli, one-line help shown by --help)
SUBCOMMANDS: dict[str, tuple[str, str]] = {
    "simulate": ("simulate", "Integrate the paper's model offline and write its trajectory."),
    "sim": ("sim", "Serve the simulated rig on a pseudo-terminal (or TCP)."),
    "ports": ("ports", "List the serial ports of this machine."),
    "info": ("info", "Handshake with a rig and print what it reports."),
    "stop": ("stop", "Stop both wheels of a rig."),
    "config": ("config", "Read or change the settings kept on a rig's board."),
    "run": ("run", "Run a wheel-speed profile on a rig; CSV, progress, summary."),
    "goto": ("goto", "Drive the body to a displacement or to a pose in the plane; stop there."),
    "follow": ("follow", "Drive the body along a path of waypoints and stop at its end."),
    "sweep": ("sweep", "Run a grid of planar-model runs over any parameter; table and picture."),
    "optimize": ("optimize", "Search wheel profiles for the best gait on a surface (Optuna)."),
    "replay": ("replay", "Turn a CSV of run or simulate into a Rerun recording or live view."),
    "fit": ("fit", "Fit mu, M0, k (or planar parameters) to a recorded run, with intervals."),
    "compare": ("compare", "Compare the model with a recorded run: differences and pictures."),
    "firmware": ("firmware", "Build the Arduino firmware and flash it onto the board."),
    "check": ("check", "Check a rig's wiring, telemetry and watchdog (bring-up)."),
    "tune": ("tune", "Tune one wheel's speed loop from step tests; keep the gains if better."),
    "track": ("track", "Track the rig's markers in a video; calibrate; print markers; film a sim."),
}


class LazyGroup(OneLineParsing, click.Group):
    """A click group whose subcommands are imported on first use; usage errors in one line."""

    def list_commands(self, ctx: click.Context) -> list[str]:
        return sorted(SUBCOMMANDS)

    def get_command(self, ctx: click.Context, cmd_name: str) -> click.Command | None:
        entry = SUBCOMMANDS.get(cmd_name)
        if entry is None:
            return None
        module = importlib.import_module(f"eccbridge.cli.{entry[0]}")
        command: click.Command = module.command
        return command

    def format_commands(self, ctx: click.Context, formatter: click.HelpFormatter) -> None:
        rows = [(name, SUBCOMMANDS[name][1]) for name in self.list_commands(ctx)]
        with formatter.section("Commands"):
            formatter.write_dl(rows)

    def resolve_command(
        self, ctx: click.Context, args: list[str]
    ) -> tuple[str | None, click.Command | None, list[str]]:
        try:
            return super().resolve_command(ctx, args)
        except click.UsageError as exc:
            fail(
                f"{usage_message(exc)} (eccbridge --help lists the commands)", UsageError.exit_code
            )

    def all_commands(self, ctx: click.Context) -> dict[str, click.Command]:
        """Every command by name (imports each module: for checking a config file)."""
        found = {name: self.get_command(ctx, name) for name in SUBCOMMANDS}
        return {name: command for name, command in found.items() if command is not None}


@click.group(
    cls=LazyGroup, name="eccbridge", context_settings=CONTEXT_SETTINGS,
    invoke_without_command=True, no_args_is_help=False,
)  # fmt: skip
@click.version_option(
    __version__, "-V", "--version", prog_name="eccbridge", message="%(prog)s %(version)s"
)
@click.option(
    "--config", "config_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
    envvar=configfile.CONFIG_ENV, show_envvar=True, metavar="FILE.toml",
    help="Defaults for the options (default ~/.config/eccbridge/config.toml; the command line and "
    "the environment win over it).",
)  # fmt: skip
@click.option("-v", "--verbose", count=True, help="Show more (-v notes, -vv debug).")
@click.option("-q", "--quiet", count=True, help="Show errors only, no warnings.")
@click.pass_context
@one_line_errors
def main(ctx: click.Context, config_path: Path | None, verbose: int, quiet: int) -> None:
    """eccbridge: drive, record and simulate the two-eccentric vibration robot."""
    ctx.meta[VERBOSITY_META] = verbose - quiet
    logs.configure(verbose - quiet)
    name = ctx.invoked_subcommand
    if name is None:  # bare `eccbridge`: the help, a question answered (exit 0)
        click.echo(ctx.get_help())
        return
    group = ctx.command
    assert isinstance(group, LazyGroup)
    source, data = configfile.load(config_path)
    if source is None:
        return
    ctx.default_map = {name: configfile.defaults_for(data, source, name, group.all_commands(ctx))}
