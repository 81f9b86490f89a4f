"""What a fit or a comparison tells its user: a table, JSON, a params file, a report directory.

The report is Markdown with SVG pictures in the manner of the paper's Fig. 8 (body displacement
against time, measured and modelled), plus the displacement per wheel revolution (the paper's
measure of a run, Fig. 3), the wheel speed over one revolution, and the position residuals,
where a model that does not explain the run shows at a glance.
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from eccbridge.errors import UsageError
from eccbridge.plotting.svg import Series, line_plot, write_svg

from .overlay import Agreement, Overlay, agreement, revolutions, typical_revolution

MEASURED = "#7f7f7f"
MODEL = "#d62728"


@dataclass(frozen=True, slots=True)
class Row:
    """One line of the results table."""

    name: str
    value: float
    low: float
    high: float
    unit: str
    status: str


@dataclass
class Findings:
    """Everything a report shows: estimates (fit only), checks, agreement, notes."""

    title: str
    overlay: Overlay
    rows: list[Row] = field(default_factory=list)
    checks: list[tuple[str, float, float, bool, str]] = field(default_factory=list)
    notes: list[str] = field(default_factory=list)
    meta: dict[str, str] = field(default_factory=dict)

    @property
    def agreement(self) -> Agreement:
        """RMS and final differences, steps per revolution."""
        return agreement(self.overlay)

    @property
    def problems(self) -> list[str]:
        """Failed checks as sentences."""
        return [text for _n, _v, _l, ok, text in self.checks if not ok]


def _fmt(v: float) -> str:
    if not math.isfinite(v):
        return "inf" if v > 0 else ("-inf" if v < 0 else "nan")
    return f"{v:.6g}"


def table(rows: Sequence[Row]) -> str:
    """The results as a fixed-width text table (value, 95 % interval, unit, status)."""
    head = ("parameter", "value", "95 % interval", "unit", "")
    body = []
    for r in rows:
        if r.status == "fixed":
            iv, note = "(fixed)", ""
        elif r.status == "fitted":
            iv, note = f"[{_fmt(r.low)}, {_fmt(r.high)}]", ""
        else:
            iv, note = f"[{_fmt(r.low)}, {_fmt(r.high)}]", r.status
        body.append((r.name, _fmt(r.value), iv, r.unit, note))
    widths = [max(len(x[i]) for x in [head, *body]) for i in range(4)]
    lines = []
    for cells in [head, *body]:
        text = "  ".join(c.ljust(w) for c, w in zip(cells[:4], widths, strict=True))
        lines.append((text + ("  " + cells[4] if cells[4] else "")).rstrip())
    return "\n".join(lines)


def to_json(f: Findings, extra: Mapping[str, Any] | None = None) -> dict[str, Any]:
    """A JSON-ready summary (numbers as numbers, nan and inf as null)."""

    def num(v: float) -> float | None:
        return v if math.isfinite(v) else None

    a = f.agreement
    out: dict[str, Any] = {
        "title": f.title,
        "run": f.overlay.run.path,
        "parameters": [
            {
                "name": r.name,
                "value": num(r.value),
                "low": num(r.low),
                "high": num(r.high),
                "unit": r.unit,
                "status": r.status,
            }
            for r in f.rows
        ],
        "checks": [
            {"name": n, "value": num(v), "limit": num(lim), "passed": ok, "meaning": text}
            for n, v, lim, ok, text in f.checks
        ],
        "agreement": {
            "rms_x_m": num(a.rms_x_m),
            "final_x_measured_m": num(a.final_x_meas_m),
            "final_x_model_m": num(a.final_x_model_m),
            "step_per_revolution_measured_m": num(a.step_meas_m),
            "step_per_revolution_model_m": num(a.step_model_m),
            "rms_wheel_angle_rad": num(a.rms_phi_rad),
            "revolutions": a.revolutions,
        },
        "explained": not f.problems,
        "problems": f.problems,
        "notes": f.notes,
    }
    if extra:
        out.update(extra)
    return out


def agreement_lines(a: Agreement) -> list[str]:
    """The comparison numbers, one per line."""
    return [
        f"final displacement: measured {a.final_x_meas_m * 1e3:+.2f} mm, model "
        f"{a.final_x_model_m * 1e3:+.2f} mm (difference {a.final_difference_m * 1e3:+.2f} mm)",
        f"RMS position difference: {a.rms_x_m * 1e3:.3f} mm",
        f"step per revolution: measured {a.step_meas_m * 1e3:+.3f} mm, model "
        f"{a.step_model_m * 1e3:+.3f} mm ({a.revolutions} revolutions)",
        f"RMS wheel angle difference: {a.rms_phi_rad * 1e3:.3f} mrad",
    ]


def write_params(path: Path, values: Mapping[str, float], header: Sequence[str]) -> Path:
    """A params TOML (``NAME = number`` lines) that simulate, sim and sweep read (--params)."""
    lines = [f"# {h}" for h in header]
    lines += [f"{k} = {float(v)!r}" for k, v in values.items()]
    try:
        path.write_text("\n".join(lines) + "\n", encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror}") from None
    return path


def _decimate(x: np.ndarray, y: np.ndarray, n: int = 4000) -> tuple[list[float], list[float]]:
    step = max(1, x.size // n)
    return [float(v) for v in x[::step]], [float(v) for v in y[::step]]


def pictures(f: Findings) -> dict[str, str]:
    """The report's SVG pictures by file name."""
    ov = f.overlay
    out: dict[str, str] = {}
    tp, xm, xo = ov.t_pose_s, ov.x_meas_m * 1e3, ov.model_x_m * 1e3
    if tp.size:
        mx, my = _decimate(tp, xm)
        ox, oy = _decimate(tp, xo)
        out["displacement.svg"] = line_plot(
            [Series("measured", mx, my, MEASURED, 1.0), Series(ov.label, ox, oy, MODEL, 1.6)],
            title="Body displacement (as the paper's Fig. 8)",
            xlabel="t (s)",
            ylabel="x (mm)",
            legend="upper left",
        )
        win = typical_revolution(ov)
        if win is not None:
            t0, t1 = win
            span = 3.0 * (t1 - t0)
            m = (tp >= t0 - span / 3) & (tp <= t0 + span)
            if np.count_nonzero(m) > 2:
                out["displacement-zoom.svg"] = line_plot(
                    [
                        Series(
                            "measured", tp[m].tolist(), xm[m].tolist(), MEASURED, 1.0, markers=True
                        ),
                        Series(ov.label, tp[m].tolist(), xo[m].tolist(), MODEL, 1.8),
                    ],
                    title="Body displacement over three revolutions",
                    xlabel="t (s)",
                    ylabel="x (mm)",
                    legend="upper left",
                )
        res = xm - xo
        rx, ry = _decimate(tp, res)
        out["residuals.svg"] = line_plot(
            [Series("measured - model", rx, ry, "#1f77b4", 1.0)],
            title="Position residual",
            xlabel="t (s)",
            ylabel="x measured - model (mm)",
            legend="upper left",
        )
    revs = revolutions(ov)
    if revs:
        idx = [float(r.index) for r in revs]
        out["per-revolution.svg"] = line_plot(
            [
                Series(
                    "measured",
                    idx,
                    [r.step_meas_m * 1e3 for r in revs],
                    MEASURED,
                    1.0,
                    markers=True,
                ),
                Series(
                    ov.label, idx, [r.step_model_m * 1e3 for r in revs], MODEL, 1.6, markers=True
                ),
            ],
            title="Displacement per wheel revolution",
            xlabel="revolution of wheel 0",
            ylabel="step (mm)",
            legend="upper left",
        )
    win = typical_revolution(ov)
    if win is not None:
        t = ov.run.t_s
        t0, t1 = win
        m = (t >= t0) & (t <= t1)
        phi = ov.run.angle_rad()
        ang = np.degrees(np.abs(phi - phi[m][0]))
        wm = np.abs(ov.measured_omega_rad_s())
        wo = np.abs(ov.model_omega_rad_s)
        mo = m & np.isfinite(wo)
        series = [Series("measured (encoder)", ang[m].tolist(), wm[m].tolist(), MEASURED, 1.0)]
        if np.count_nonzero(mo) > 1:
            series.append(Series(ov.label, ang[mo].tolist(), wo[mo].tolist(), MODEL, 1.6))
        out["wheel-speed.svg"] = line_plot(
            series,
            title=f"Wheel speed over one revolution (t = {t0:.2f} to {t1:.2f} s)",
            xlabel="wheel angle turned (deg)",
            ylabel="|omega| (rad/s)",
            legend="lower right",
        )
    return out


def write_report(directory: Path, f: Findings, params_text: str | None = None) -> Path:
    """``report.md`` and its pictures in ``directory`` (created); returns the Markdown's path."""
    try:
        directory.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise UsageError(f"cannot create report directory {directory}: {exc.strerror}") from None
    pics = pictures(f)
    for name, svg in pics.items():
        write_svg(directory / name, svg)
    a = f.agreement
    md = [f"# {f.title}", ""]
    for key, text in f.meta.items():
        md.append(f"- {key}: {text}")
    md.append("")
    if f.rows:
        md += [
            "## Parameters",
            "",
            "| parameter | value | 95 % interval | unit | status |",
            "|---|---:|---|---|---|",
        ]
        for r in f.rows:
            iv = "" if r.status == "fixed" else f"[{_fmt(r.low)}, {_fmt(r.high)}]"
            md.append(f"| `{r.name}` | {_fmt(r.value)} | {iv} | {r.unit} | {r.status} |")
        md.append("")
    md += ["## Model against run", ""] + [f"- {line}" for line in agreement_lines(a)] + [""]
    if f.checks:
        md += ["## Checks", "", "| check | value | limit | passed |", "|---|---:|---:|---|"]
        for name, v, lim, ok, _text in f.checks:
            md.append(f"| {name} | {_fmt(v)} | {_fmt(lim)} | {'yes' if ok else '**no**'} |")
        md.append("")
        if f.problems:
            md += ["**The model does not explain this run:**", ""]
            md += [f"- {p}" for p in f.problems] + [""]
    if f.notes:
        md += ["## Notes", ""] + [f"- {n}" for n in f.notes] + [""]
    captions = {
        "displacement.svg": "Body displacement against time, measured and modelled.",
        "displacement-zoom.svg": "The same over three revolutions: each step and setback.",
        "per-revolution.svg": "How far the body moved during each revolution of wheel 0.",
        "wheel-speed.svg": "Wheel speed over one revolution (the encoder by differences).",
        "residuals.svg": "Measured minus modelled position (white noise when the model fits).",
    }
    md += ["## Pictures", ""]
    for name in pics:
        md += [f"![{captions.get(name, name)}]({name})", "", captions.get(name, ""), ""]
    if params_text:
        md += ["## Parameters file", "", "```toml", params_text.rstrip(), "```", ""]
    path = directory / "report.md"
    try:
        path.write_text("\n".join(md), encoding="utf-8")
    except OSError as exc:
        raise UsageError(f"cannot write {path}: {exc.strerror}") from None
    return path


def rows_of(estimates: Sequence[Any]) -> list[Row]:
    """Table rows of the fits' estimates (objects with name, value, low, high, unit, status)."""
    return [Row(e.name, e.value, e.low, e.high, e.unit, e.status) for e in estimates]


def checks_of(checks: Sequence[Any]) -> list[tuple[str, float, float, bool, str]]:
    """Report rows of the fits' checks (objects with name, value, limit, passed, text)."""
    return [(c.name, c.value, c.limit, c.passed, c.text) for c in checks]
