"""The ``eccbridge`` command line.

The group loads each subcommand's module only when that command runs, so that ``eccbridge --help``
stays fast and the host package never imports ``sim_backend`` unless a simulation command is used.
Each subcommand lives in its own module here and exposes a click command named ``command``.
"""

from __future__ import annotations

import importlib

import click

from eccbridge import __version__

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


class LazyGroup(click.Group):
    """A click group whose subcommands are imported on first use."""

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


@click.group(cls=LazyGroup)
@click.version_option(__version__, prog_name="eccbridge")
def main() -> None:
    """eccbridge: drive, record and simulate the two-eccentric vibration robot."""
