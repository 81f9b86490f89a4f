"""``eccbridge tune PORT --wheel N``: the speed loop of one wheel, tuned from step tests."""

from __future__ import annotations

import json
import math
from pathlib import Path

import click

from eccbridge.cli.common import OneLineCommand, one_line_errors
from eccbridge.cli.rerunopts import rerun_options, start_recording, stop_recording
from eccbridge.cli.rigopts import (
    PORT_HELP,
    baud_option,
    connect_options,
    open_rig,
    port_argument,
)
from eccbridge.cli.values import FiniteFloat
from eccbridge.errors import UsageError

TELEMETRY_HZ = 100
"""Telemetry while tuning: a sample every 10 ms, some 60 per revolution at the paper's speeds."""


def _duties(_ctx: click.Context, _param: click.Parameter, text: str) -> tuple[float, float]:
    try:
        first, second = (float(x) for x in text.split(","))
    except ValueError:
        raise click.BadParameter(f"two duties A,B (e.g. 1.0,0.9), not {text!r}") from None
    if not all(math.isfinite(d) and 0.1 <= abs(d) <= 1.0 for d in (first, second)):
        raise click.BadParameter(f"duties between 0.1 and 1 in magnitude, not {text!r}")
    if first == second or (first > 0) != (second > 0):
        raise click.BadParameter("two different duties of the same sign")
    return first, second


@click.command(
    cls=OneLineCommand,
    help="Tune one wheel's speed loop: identify the wheel from two open-loop duties, compute "
    "feed-forward and PI gains, and compare a setpoint step with the gains in force and with "
    "the tuned ones (overshoot, settling time, saturation); the tuned gains go into the board's "
    "settings only if their step is better. Lift the rig (or its body) first: one wheel runs "
    f"alone near full duty. PORT: {PORT_HELP}",
)
@port_argument
@click.option("--wheel", type=click.IntRange(0, 1), required=True, help="The wheel to tune.")
@click.option(
    "--duties", default="1.0,0.9", show_default=True, callback=_duties, metavar="A,B",
    help="Open-loop identification: spin up at duty A, then step to B (both high enough for "
    "the eccentric to go over the top).",
)  # fmt: skip
@click.option(
    "--hold", "hold_s", type=FiniteFloat(0.5, 30), default=2.0, show_default=True,
    help="Seconds each identification duty is held.",
)  # fmt: skip
@click.option(
    "--step-hold", "step_hold_s", type=FiniteFloat(1.0, 60), default=4.0, show_default=True,
    help="Seconds each step test holds its start speed and its target.",
)  # fmt: skip
@click.option(
    "--lambda", "lam_s", type=FiniteFloat(0.01, 10), default=None, metavar="S",
    help="The closed loop's time constant (default: the wheel's, at least one revolution).",
)  # fmt: skip
@click.option("--no-save", is_flag=True, help="Only report: keep the gains in force.")
@click.option(
    "--svg", "svg_path", type=click.Path(dir_okay=False, path_type=Path), default=None,
    metavar="FILE.svg", help="Plot both step responses into FILE.svg.",
)  # fmt: skip
@rerun_options
@click.option("--json", "as_json", is_flag=True, help="The result as one JSON document.")
@baud_option
@connect_options
@one_line_errors
def command(
    port: str | None,
    wheel: int,
    duties: tuple[float, float],
    hold_s: float,
    step_hold_s: float,
    lam_s: float | None,
    no_save: bool,
    svg_path: Path | None,
    save_path: Path | None,
    viewer: bool,
    as_json: bool,
    baud: int,
    connect_timeout_s: float,
    reset_wait_s: float | None,
) -> None:
    """Tune, print both steps and what was kept."""
    from eccbridge.bringup.tune import TuneSettings, response_svg, run_tune

    if svg_path is not None and not svg_path.parent.is_dir():
        raise UsageError(f"--svg: no directory {svg_path.parent}")
    settings = TuneSettings(duties, hold_s, step_hold_s, lam_s)
    progress = None if as_json else lambda m: click.echo(f"... {m}", err=True)
    with open_rig(port, baud, connect_timeout_s, reset_wait_s) as rig:
        port = rig.port_name
        rig.set_telemetry(TELEMETRY_HZ)
        logger = start_recording(rig, save_path, viewer, {"command": f"tune --wheel {wheel}"})
        try:
            result = run_tune(rig, wheel, settings, save=not no_save, progress=progress)
        finally:
            stop_recording(rig, logger)
    if svg_path is not None:
        from eccbridge.plotting.svg import write_svg

        write_svg(svg_path, response_svg(result))
    steps = {"before": result.before_step, "tuned": result.tuned_step}
    if as_json:
        plant = result.plant
        doc = {
            "port": port,
            "wheel": wheel,
            "plant": {
                "gain_rad_s_per_duty": plant.gain_rad_s,
                "tau_s": plant.tau_s,
                "speeds_rad_s": list(plant.speeds_rad_s),
                "swing_rad_s": plant.swing_rad_s,
            },
            "before": vars(result.before),
            "tuned": vars(result.tuned),
            "saved": result.saved,
            "steps": {
                name: {
                    "start_rad_s": m.start_rad_s,
                    "target_rad_s": m.target_rad_s,
                    "overshoot_pct": m.overshoot_pct,
                    "settling_s": m.settling_s if math.isfinite(m.settling_s) else None,
                    "final_error_pct": m.final_error_pct,
                    "saturated_share": m.saturated_share,
                    "within_bounds": m.within_bounds,
                }
                for name, m in steps.items()
            },
        }
        click.echo(json.dumps(doc, indent=2))
        return
    p = result.plant
    click.echo(
        f"wheel {wheel}: {p.gain_rad_s:.1f} rad/s per duty, time constant {p.tau_s:.3f} s, "
        f"gravity swings the speed by +-{p.swing_rad_s:.1f} rad/s within a revolution"
    )
    b, t = result.before_step, result.tuned_step
    click.echo(f"step {b.start_rad_s:.2f} -> {b.target_rad_s:.2f} rad/s (revolution-averaged):")
    click.echo(f"  in force  {result.before.text()}: {b.text()}")
    click.echo(f"  tuned     {result.tuned.text()}: {t.text()}")
    for name, m in (("the gains in force", b), ("the tuned gains", t)):
        if m.saturated_share > 0.05:
            click.echo(
                f"note: with {name} the duty was at its limit {m.saturated_share:.0%} "
                "of the step: the loop asked for more than full duty (kp against gravity's swing "
                "on every revolution, or more speed than the motor gives)"
            )
    if result.saved:
        click.echo(f"saved the tuned gains of wheel {wheel} to the board's settings")
    elif no_save:
        click.echo("not saved (--no-save); the gains in force are unchanged")
    else:
        click.echo("kept the gains in force: the tuned ones were not better")
    if svg_path is not None:
        click.echo(f"wrote {svg_path}")
