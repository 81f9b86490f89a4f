"""Regenerate ``docs/paper-reproduction.md`` and its pictures from the model.

Run ``python -m eccbridge.studies.reproduction`` from the repository root (``--docs DIR`` to write
elsewhere). Everything in the document is computed here, from Table 3's parameters and the
friction coefficients of Table 2 (the planar model's Fig. 3/4 grid with its default parameters,
on all cores); the text around the numbers that depends on them (agreement or
not with the paper's observations) is decided by the numbers too, so a change in the model
cannot leave a stale claim behind. The output is deterministic: rerunning on an unchanged model
reproduces the files byte for byte.
"""

from __future__ import annotations

import argparse
import bisect
import itertools
import math
from dataclasses import dataclass
from pathlib import Path

from eccbridge.plotting.svg import Series, line_plot, write_svg
from eccbridge.studies.sweep import paper_grid, reproduction_section, run_grid
from eccbridge.studies.sweep import picture as planar_picture
from sim_backend.model.equations import stick_threshold_rad_s
from sim_backend.model.line import LineRig, Mode, Trajectory
from sim_backend.model.params import Params
from sim_backend.model.prescribed import find_stick_threshold

TABLE2 = (
    ("Laminated chipboard 1", 0.31),
    ("Glass", 0.52),
    ("Laminated chipboard 2", 0.35),
    ("Plywood", 0.34),
    ("Plastic", 0.32),
)
TRANSIENT_S = 5.0
STEADY_S = 25.0
RATE_HZ = 2000.0
RPM = 60.0 / (2.0 * math.pi)
TAU = 2.0 * math.pi


@dataclass(frozen=True)
class SurfaceResult:
    name: str
    mu: float
    from_rest_m: float
    steady_m: float
    steady_rpm: float
    stick_share: float
    revs: list[float]
    x_mm: list[float]


def _x_at_angle(tr: Trajectory, phi: float) -> tuple[float, float]:
    """(x, t) where the wheel angle first reaches ``phi``, interpolated between samples."""
    i = bisect.bisect_left(tr.phi_rad, phi)
    if i == 0 or i >= len(tr.phi_rad):
        raise ValueError(f"angle {phi} not reached in the run")
    p0, p1 = tr.phi_rad[i - 1], tr.phi_rad[i]
    f = (phi - p0) / (p1 - p0)
    return (
        tr.x_m[i - 1] + f * (tr.x_m[i] - tr.x_m[i - 1]),
        tr.t_s[i - 1] + f * (tr.t_s[i] - tr.t_s[i - 1]),
    )


def _surface(name: str, mu: float) -> SurfaceResult:
    rig = LineRig(Params(mu=mu), rtol=1e-10, atol=1e-12)
    tr = rig.run(12.0, 1.0, RATE_HZ)
    x11, _t11 = _x_at_angle(tr, 11 * TAU)
    x5, t5 = _x_at_angle(tr, 5 * TAU)
    x16, t16 = _x_at_angle(tr, 16 * TAU)
    n11 = bisect.bisect_left(tr.phi_rad, 11 * TAU) + 1
    step = max(1, n11 // 1500)
    return SurfaceResult(
        name,
        mu,
        x11,
        x16 - x5,
        11 * TAU / (t16 - t5) * RPM,
        tr.stick_share,
        [p / TAU for p in tr.phi_rad[:n11:step]],
        [x * 1e3 for x in tr.x_m[:n11:step]],
    )


def _fmt_mm(x_m: float) -> str:
    v = x_m * 1e3
    return "0.000" if abs(v) < 5e-4 else f"{v:.3f}"


def generate(docs: Path) -> str:
    """Compute everything, write the pictures under ``docs/img`` and return the Markdown."""
    p = Params()
    img = docs / "img"

    # Table 3 from rest: transient, then a steady window.
    rig = LineRig(p, rtol=1e-10, atol=1e-12)
    first = rig.run(TRANSIENT_S, 1.0, 200.0)
    steady = rig.run(STEADY_S, 1.0, 200.0)
    s0, s1 = steady.initial, steady.final
    mean_rpm = (s1.phi_rad - s0.phi_rad) / (s1.t_s - s0.t_s) * RPM
    mean_v = (s1.x_m - s0.x_m) / (s1.t_s - s0.t_s)
    revs = (s1.phi_rad - s0.phi_rad) / TAU
    events_per_rev = len(steady.transitions) / revs
    stick_all = (first.stick_time_s + steady.stick_time_s) / (TRANSIENT_S + STEADY_S)
    slides: list[float] = []
    start_x: float | None = None
    for tr_ev in steady.transitions:
        if tr_ev.slip_dir != 0 and start_x is None:
            start_x = tr_ev.x_m
        elif tr_ev.slip_dir == 0 and start_x is not None:
            slides.append(tr_ev.x_m - start_x)
            start_x = None
    sgn = -1.0 if mean_v < 0 else 1.0
    fwd = [d for d in slides if d * sgn > 0]
    back = [d for d in slides if d * sgn < 0]
    slides_per_rev = len(slides) / revs
    fwd_mm = abs(sum(fwd)) / max(1, len(fwd)) * 1e3
    back_mm = abs(sum(back)) / max(1, len(back)) * 1e3
    omega_min = min(min(first.omega_rad_s[1:]), min(steady.omega_rad_s))
    n_min = min(min(first.N_n), min(steady.N_n))
    n_max = max(max(first.N_n), max(steady.N_n))
    fig8 = Trajectory()
    for tr in (first, steady):
        for t, x in zip(tr.t_s, tr.x_m, strict=True):
            if t <= 10.0 + 1e-9 and (not fig8.t_s or t > fig8.t_s[-1]):
                fig8.t_s.append(t)
                fig8.x_m.append(x)
    write_svg(
        img / "paper-fig8-x.svg",
        line_plot(
            [Series("x(t), Table 3, duty 1, from rest", fig8.t_s, fig8.x_m)],
            title="Displacement of the case (cf. the paper's Fig. 8)",
            xlabel="t (s)",
            ylabel="x (m)",
            legend="upper right",
        ),
    )
    # Two revolutions in the steady state, with the stick phases marked.
    zoom = LineRig(p, rtol=1e-10, atol=1e-12)
    zoom.advance(TRANSIENT_S, 1.0)
    z = zoom.run(1.0, 1.0, 2000.0)
    zt = [t - z.t_s[0] for t in z.t_s]
    zx = [(x - z.x_m[0]) * 1e3 for x in z.x_m]
    zstick = [x if m is Mode.STICK else math.nan for x, m in zip(zx, z.mode, strict=True)]
    write_svg(
        img / "paper-x-zoom.svg",
        line_plot(
            [
                Series("x (slip)", zt, zx, width=1.4),
                Series("x (stick)", zt, zstick, width=3.0),
            ],
            title=f"One second of the steady motion (from t = {TRANSIENT_S:g} s)",
            xlabel=f"t \u2212 {TRANSIENT_S:g} s (s)",
            ylabel="x \u2212 x(5 s) (mm)",
            legend="upper right",
        ),
    )

    surfaces_zero = _surface("(no friction)", 0.0)
    surfaces_zero_rpm = surfaces_zero.steady_rpm
    surfaces = [surfaces_zero]
    surfaces += [_surface(name, mu) for name, mu in sorted(TABLE2, key=lambda it: it[1])]
    write_svg(
        img / "paper-table2-x.svg",
        line_plot(
            [Series(f"mu = {s.mu:.2f}", s.revs, s.x_mm) for s in surfaces],
            title="Displacement over the first 11 revolutions from rest",
            xlabel="wheel revolutions",
            ylabel="x (mm)",
            legend="lower left",
            xlim=(0.0, 11.0),
        ),
    )
    table2 = [s for s in surfaces if s.mu > 0]
    mags = [abs(s.from_rest_m) for s in table2]
    falls = all(a > b for a, b in itertools.pairwise(mags))
    steady_mags = [abs(s.steady_m) for s in table2]
    steady_falls = all(a > b for a, b in itertools.pairwise(steady_mags))
    zero = surfaces[0]
    zero_ok = abs(zero.from_rest_m) < 1e-6 and abs(zero.steady_m) < 1e-6

    w_num = find_stick_threshold(p)
    w_cf = stick_threshold_rad_s(p)

    lines: list[str] = []
    add = lines.append
    add("# Reproducing the paper's single-eccentric model")
    add("")
    add("<!-- Generated by `python -m eccbridge.studies.reproduction`; do not edit by hand. -->")
    add("")
    add(
        "Generated by `python -m eccbridge.studies.reproduction` (run from the repository root; it "
        "rewrites this file and the pictures in `docs/img/`). The model is the paper's "
        "section 3, eqs. (1)-(7), integrated by `sim_backend.model.line.LineRig` with exact "
        "stick/slip events (see [model.md](model.md)), at rtol = 1e-10."
    )
    add("")
    add("## Parameters (Table 3)")
    add("")
    add("| name | value | unit | meaning |")
    add("|---|---|---|---|")
    for name, value in p.as_dict().items():
        unit, desc = Params.describe(name)
        add(f"| `{name}` | {value:g} | {unit} | {desc} |")
    add("")
    add(
        "Start from rest: x = 0, v = 0, phi = 0 (eccentric hanging down), omega = 0; motor at "
        "duty 1, so M = M0 - k*omega, which is eq. (4) as long as omega >= 0."
    )
    add("")
    add("## The run with Table 3")
    add("")
    add("| quantity | model | paper |")
    add("|---|---|---|")
    add(
        f"| mean wheel speed, t = {TRANSIENT_S:g}-{TRANSIENT_S + STEADY_S:g} s | "
        f"{mean_rpm:.1f} rpm | 125 rpm (Table 1, the real rig) |"
    )
    add(
        f"| mean velocity of the case, same window | {mean_v * 1e3:.2f} mm/s "
        f"({'towards -x' if mean_v < 0 else 'towards +x'}) | not given |"
    )
    add(f"| share of time in stick, same window | {steady.stick_share:.3f} | not given |")
    add(f"| share of time in stick, whole run from rest | {stick_all:.3f} | not given |")
    add(f"| mode changes per revolution, steady | {events_per_rev:.2f} | |")
    add(f"| lowest wheel speed after the start | {omega_min:.3f} rad/s | |")
    add(f"| normal force N, min / max | {n_min:.2f} N / {n_max:.2f} N | |")
    add("")
    diff = (mean_rpm - 125.0) / 125.0 * 100.0
    add(
        f"The model's mean wheel speed is {mean_rpm:.1f} rpm, {abs(diff):.1f} % "
        f"{'below' if diff < 0 else 'above'} the 125 rpm that Table 1 reports for the real "
        "rig. The motor line's no-load speed, M0/k = "
        f"{p.M0_n_m / p.k_n_m_s:.2f} rad/s = {p.M0_n_m / p.k_n_m_s * RPM:.1f} rpm, is not "
        "reached on average: the wheel spends longer on the rising half of its circle than on "
        "the falling half, so the time average of the gravity torque opposes the motor (even "
        f"with mu = 0 the mean is {surfaces_zero_rpm:.1f} rpm), and friction takes the rest."
        + (
            " The wheel speed stays positive throughout, so eq. (4) with |omega| and the "
            "duty law give the same run."
            if omega_min > 0
            else " The wheel speed dips below zero, where eq. (4) and the duty law differ."
        )
    )
    add("")
    add("![x(t) over the first 10 s](img/paper-fig8-x.svg)")
    add("")
    add(
        f"In the steady motion each revolution has {slides_per_rev:.2f} slides: on average one "
        f"of {fwd_mm:.2f} mm towards {'-x' if mean_v < 0 else '+x'} and one of {back_mm:.2f} mm "
        "back, separated by stick phases (thick in the picture), during which x is exactly "
        "constant:"
    )
    add("")
    add("![one second of the steady motion](img/paper-x-zoom.svg)")
    add("")
    add("## Table 2's surfaces: displacement over 11 revolutions")
    add("")
    add(
        "Each run starts from rest with Table 3's parameters and only mu changed. 'From rest' "
        "is x when the wheel completes its 11th revolution (phi = 22*pi); 'steady' is the "
        "displacement from the end of revolution 5 to the end of revolution 16. Positions at a "
        f"given angle are interpolated between samples {1e3 / RATE_HZ:g} ms apart."
    )
    add("")
    add("| surface | mu | from rest (mm) | steady (mm) | wheel speed, steady (rpm) | stick share |")
    add("|---|---|---|---|---|---|")
    for s in surfaces:
        add(
            f"| {s.name} | {s.mu:.2f} | {_fmt_mm(s.from_rest_m)} | {_fmt_mm(s.steady_m)} | "
            f"{s.steady_rpm:.1f} | {s.stick_share:.3f} |"
        )
    add("")
    add("![x against revolutions for each mu](img/paper-table2-x.svg)")
    add("")
    order = ", ".join(f"{s.mu:.2f}" for s in table2)
    if falls and steady_falls:
        verdict = (
            "**The model agrees with the experiments on the trend:** over Table 2's "
            f"coefficients (in rising order {order}) the displacement falls monotonically, "
            f"from {abs(table2[0].from_rest_m) * 1e3:.1f} mm to "
            f"{abs(table2[-1].from_rest_m) * 1e3:.1f} mm over 11 revolutions from rest."
        )
    else:
        verdict = (
            "**The model does not reproduce the experiments' trend:** over Table 2's "
            f"coefficients (in rising order {order}) the displacement does not fall "
            "monotonically."
        )
    add(verdict)
    if zero_ok:
        add(
            "With mu = 0 the net displacement over whole revolutions is zero, as the paper "
            "states: without friction the centre of mass cannot move (eq. 3 with F = 0), and "
            "x = -m1*a/(m+m1)*sin(phi) returns to 0 whenever the wheel completes a turn; the "
            "case only oscillates."
        )
    else:
        add("With mu = 0 the model shows a net displacement, unlike the paper's statement.")
    add(
        f"Per revolution the model moves the case {abs(table2[0].steady_m) / 11 * 1e3:.1f} mm "
        f"(mu = {table2[0].mu:.2f}) to {abs(table2[-1].steady_m) / 11 * 1e3:.1f} mm "
        f"(mu = {table2[-1].mu:.2f}). The paper reports its measurements only as a chart "
        "(Fig. 3) whose numbers are not in the text, so only the trend is compared here."
    )
    add("")
    add("## Ideal speed control: the wheel speed below which the case never moves")
    add("")
    add(
        "With the eccentric driven at an exactly constant speed (prescribed motion, "
        "`sim_backend.model.prescribed`), a bisection on simulated runs from rest finds the "
        "largest speed at which the case stays stuck for a whole revolution (and hence for "
        "ever). From eqs. (1)-(2) with phi = omega*t and v = 0, stick needs "
        "m1*a*omega^2*|sin phi| <= mu*((m+m1)*g + m1*a*omega^2*cos phi) for all phi, which gives "
        "omega*^2 = mu*(m+m1)*g / (m1*a*sqrt(1+mu^2))."
    )
    add("")
    add("| | omega* (rad/s) | rpm |")
    add("|---|---|---|")
    add(f"| bisection on simulations, mu = {p.mu:g} | {w_num:.10f} | {w_num * RPM:.4f} |")
    add(f"| closed form | {w_cf:.10f} | {w_cf * RPM:.4f} |")
    add("")
    add(f"Relative difference: {abs(w_num - w_cf) / w_cf:.1e}.")
    below = mean_rpm < w_cf * RPM
    add(
        f"The threshold, {w_cf * RPM:.1f} rpm, is practically Table 1's 125 rpm. "
        + (
            f"The free-running model's mean wheel speed ({mean_rpm:.1f} rpm) is below it, yet "
            "the case moves: under the motor law of eq. (4) the wheel slows on the way up and "
            "speeds up on the way down, and the peaks of its speed and acceleration, not the "
            "mean, break the friction cone."
            if below
            else f"The free-running model's mean wheel speed ({mean_rpm:.1f} rpm) is above it."
        )
    )
    add("")
    add("## Notes on the paper's equations")
    add("")
    add(
        "- Eq. (3) prints the centre-of-mass velocity as v0 = xdot + a*xi*phidot*cos(phi) with "
        "xi = m1*a/(m+m1), which has one factor a too many; the model uses "
        "v0 = xdot + xi*phidot*cos(phi), the derivative of the centre of mass's position."
    )
    add("- Table 3 gives k in N*m*s; as it multiplies an angular speed it is taken as N*m*s/rad.")
    add(
        "- The paper integrates with a fixed-step fourth-order Runge-Kutta method; this model "
        "locates every stick/slip change as an event instead, so no step straddles a "
        "discontinuity of the friction force."
    )
    add("")
    results = run_grid(paper_grid())
    write_svg(img / "planar-sweep.svg", planar_picture(results))
    lines.extend(reproduction_section(results, "planar-sweep.svg"))
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:
    """Command-line entry: write the document and pictures."""
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--docs", type=Path, default=Path("docs"), help="docs directory")
    args = parser.parse_args(argv)
    text = generate(args.docs)
    out = args.docs / "paper-reproduction.md"
    out.write_text(text, encoding="utf-8")
    print(f"wrote {out} and pictures in {args.docs / 'img'}")


if __name__ == "__main__":
    main()
