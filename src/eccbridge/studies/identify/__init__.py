"""From runs to the model: identify the rig's parameters and compare model and experiment.

The paper compares its model with tracked experiments using parameters set by hand (Table 3).
This package answers the reverse question for a rig owner's own runs: which friction
coefficient and which motor line (M0, k of eq. 4) explain a run, how well, and how sure that
is (docs/identification.md).

- :mod:`.rundata`: a run CSV (and a track) as arrays, checked;
- :mod:`.wheel`: the motor line from the wheel's motion while the case sticks;
- :mod:`.shooting`, :mod:`.linefit`: the line model on the run, mu, M0 and k with intervals;
- :mod:`.planarfit`: the same for the planar model and runs of the transversal wheel;
- :mod:`.gauss`: least squares with local blocks, profile-likelihood intervals;
- :mod:`.compare`: the model with given parameters against a run;
- :mod:`.overlay`, :mod:`.report`, :mod:`.recording`: numbers, pictures and Rerun output.

:func:`fit_run` is what ``eccbridge fit`` calls.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path

from sim_backend.model.params import Params
from sim_backend.model.planar_params import PLANAR_SPEC, PlanarParams

from .linefit import LINE_FITTABLE, LineFitResult, fit_line
from .overlay import Overlay
from .planarfit import PLANAR_DEFAULT, PlanarFitResult, fit_planar
from .report import Findings, checks_of, rows_of
from .rundata import RunData, load_run

__all__ = [
    "LINE_FITTABLE",
    "PLANAR_DEFAULT",
    "FitOutcome",
    "RunData",
    "fit_line",
    "fit_planar",
    "fit_run",
    "line_params",
    "load_run",
    "planar_params",
]


Overriding = Mapping[str, float] | Sequence[str]
"""Parameter values on top of a file: numbers by name, or ``NAME=VALUE`` strings."""


def line_params(params_file: Path | None, items: Overriding = ()) -> Params:
    """Table 3, then the params file, then the overrides (as ``simulate``)."""
    return Params.from_sources(params_file, items)


def planar_params(params_file: Path | None, items: Overriding = ()) -> PlanarParams:
    """The planar defaults, then the params file, then the overrides (as ``sim``)."""
    return PlanarParams.from_sources(params_file, items)


@dataclass
class FitOutcome:
    """A fit's findings (for tables, JSON, reports) and the parameter values it gives."""

    findings: Findings
    values: dict[str, float]
    """Fitted values, then the given values that differ from the model's defaults."""
    model: str
    simulations: int

    def params_text(self, source: str) -> str:
        """The params TOML: ``NAME = number`` lines that simulate, sim and sweep read."""
        rows = {r.name: r for r in self.findings.rows}
        head = [
            f"# Parameters of the {self.model} model fitted to {source} by eccbridge fit.",
            "# 95 % intervals: "
            + ", ".join(
                f"{n} [{r.low:.6g}, {r.high:.6g}]" for n, r in rows.items() if r.status == "fitted"
            ),
        ]
        body = [f"{k} = {v!r}" for k, v in self.values.items()]
        return "\n".join(head + body) + "\n"


def _given(params: object, defaults: object, names: Mapping[str, object]) -> dict[str, float]:
    return {
        n: float(getattr(params, n)) for n in names if getattr(params, n) != getattr(defaults, n)
    }


def fit_run(
    run: RunData,
    model: str,
    names: Sequence[str],
    params_file: Path | None = None,
    items: Overriding = (),
    *,
    progress: Callable[[str], None] | None = None,
) -> FitOutcome:
    """Fit ``names`` of ``model`` (``line`` or ``planar``) to ``run``."""
    if model == "line":
        base = line_params(params_file, items)
        lr: LineFitResult = fit_line(run, base, names, progress=progress)
        ov = Overlay(
            run, lr.model_phi_rad, lr.model_omega_rad_s, lr.model_x_m, "line model, fitted"
        )
        findings = Findings(
            "eccbridge fit (line model)",
            ov,
            rows_of(lr.estimates),
            checks_of(lr.checks),
            list(lr.notes),
        )
        values = {n: float(getattr(lr.params, n)) for n in names}
        given = _given(base, Params(), dict.fromkeys(Params.names()))
        values.update({k: v for k, v in given.items() if k not in values})
        return FitOutcome(findings, values, model, lr.simulations)
    base_p = planar_params(params_file, items)
    pr: PlanarFitResult = fit_planar(run, base_p, names, progress=progress)
    ov = Overlay(run, pr.model_phi_rad, pr.model_omega_rad_s, pr.model_x_m, "planar model, fitted")
    findings = Findings(
        "eccbridge fit (planar model)",
        ov,
        rows_of(pr.estimates),
        checks_of(pr.checks),
        list(pr.notes),
    )
    values = {n: float(getattr(pr.params, n)) for n in names}
    given = _given(base_p, PlanarParams(), PLANAR_SPEC)
    values.update({k: v for k, v in given.items() if k not in values})
    return FitOutcome(findings, values, model, pr.simulations)
