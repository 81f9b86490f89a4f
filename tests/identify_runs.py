"""Runs recorded on the simulated device for the identification tests and benchmark.

The device is the virtual firmware in front of the model (``sim://`` in lockstep, so a run is
deterministic and goes as fast as the host reads), with the telemetry and the ground truth at
500 Hz on a 1 Mbaud line. The CSV is what ``eccbridge run`` writes: encoder counts (the
device's quantisation), the duties, and the true pose, to which :func:`with_pose_noise` adds
Gaussian noise as a tracker would.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from eccbridge import profiles
from eccbridge.recording import CsvWriter
from eccbridge.rig import Rig

ROOT = Path(__file__).resolve().parents[1]
IDENT_LINE = ROOT / "examples" / "profiles" / "ident-line.toml"
TABLE3 = {"mu": 0.3, "M0_n_m": 0.341, "k_n_m_s": 0.020}


@dataclass(frozen=True)
class TrueRig:
    """The parameters a recorded run was made with."""

    mu: float
    M0_n_m: float
    k_n_m_s: float
    model: str = "line"

    def url(self, extra: str = "") -> str:
        q = (
            f"sim://?lockstep=1&model={self.model}&baud=1000000&mu={self.mu!r}"
            f"&M0_n_m={self.M0_n_m!r}&k_n_m_s={self.k_n_m_s!r}{extra}"
        )
        return q


def record(
    rig_params: TrueRig,
    profile: str | Path,
    csv_path: Path,
    *,
    rate_hz: int = 500,
    duration_s: float | None = None,
    extra: str = "",
    allow_model_error: bool = False,
) -> Path:
    """Run ``profile`` on the simulated rig and write the run CSV (with ground truth)."""
    prof = profiles.load(str(profile))
    with Rig.open(rig_params.url(extra), reconnect=False) as rig:
        with CsvWriter(csv_path, truth=True) as writer:
            rig.add_listener(writer)
            rig.reset_encoders()
            rig.set_telemetry(rate_hz, ground_truth=True)
            profiles.run_profile(rig, prof, duration_s=duration_s)
            rig.remove_listener(writer)
        model_error = getattr(getattr(rig._port, "link", None), "device", None)
        model_error = getattr(model_error, "model_error", None)
    if model_error is not None and not allow_model_error:
        raise RuntimeError(f"the simulated rig's model stopped: {model_error}")
    return csv_path


def with_pose_noise(src: Path, dst: Path, sigma_m: float, seed: int) -> Path:
    """A copy of a run CSV with N(0, sigma) added to x_m and y_m (a tracker's noise)."""
    rng = np.random.default_rng(seed)
    with src.open(newline="") as fh:
        rows = list(csv.reader(fh))
    header = rows[0]
    ix, iy = header.index("x_m"), header.index("y_m")
    out = [header]
    for row in rows[1:]:
        r = list(row)
        for i in (ix, iy):
            r[i] = f"{float(r[i]) + rng.normal(0.0, sigma_m):.7f}"
        out.append(r)
    with dst.open("w", newline="") as fh:
        csv.writer(fh, lineterminator="\n").writerows(out)
    return dst


def turns_over(rig: TrueRig, duration_s: float = 2.0) -> bool:
    """Whether the rig's motor turns the eccentric over at full duty (the line model, clamped).

    A motor too weak for it (M0 below about m1*a*g with a large k) only swings the wheel; the
    case then never slides, and no run can identify mu.
    """
    from sim_backend.model.line import LineRig
    from sim_backend.model.params import Params

    p = Params(mu=5.0, M0_n_m=rig.M0_n_m, k_n_m_s=rig.k_n_m_s)
    line = LineRig(p)
    line.advance(duration_s, -1.0)
    return abs(line.state.phi_rad) > 2.0 * np.pi


def sample_rig(seed: int, *, turning: bool = True) -> TrueRig:
    """Parameters drawn for one seed: mu in [0.25, 0.55], M0 within 20 %, k within 30 %.

    With ``turning`` (the accuracy tests) draws whose motor cannot turn the wheel over are
    drawn again: mu is not identifiable there (tested on its own).
    """
    rng = np.random.default_rng(1000 + seed)
    while True:
        rig = TrueRig(
            mu=float(rng.uniform(0.25, 0.55)),
            M0_n_m=TABLE3["M0_n_m"] * float(rng.uniform(0.8, 1.2)),
            k_n_m_s=TABLE3["k_n_m_s"] * float(rng.uniform(0.7, 1.3)),
        )
        if not turning or turns_over(rig):
            return rig


IDENT_SHORT = "w0=duty:0.5@0.6s+duty:0@0.6s+duty:-1@1.6s+duty:0@0.6s+duty:1@1.6s"
"""ident-line.toml in half the time (5 s), for the tests."""


@dataclass(frozen=True)
class SeedOutcome:
    """One seed of the accuracy test: the true rig and what the fit said."""

    seed: int
    rig: TrueRig
    estimates: dict[str, tuple[float, float, float, str]]
    problems: list[str]
    error: str | None


def record_and_fit(seed: int, directory: str, rate_hz: int = 250) -> SeedOutcome:
    """Record the short identification run for ``seed``, add 0.5 mm pose noise, fit it.

    A seed whose rig cannot make the case slide (a motor too weak to turn the wheel over) is
    fitted for M0 and k alone; ``error`` then holds the one line the full fit gave.
    """
    from eccbridge.errors import UsageError
    from eccbridge.studies.identify import fit_line, load_run
    from sim_backend.model.params import Params

    rig = sample_rig(seed)
    raw = Path(directory) / f"seed{seed}.csv"
    record(rig, IDENT_SHORT, raw, rate_hz=rate_hz)
    noisy = with_pose_noise(raw, Path(directory) / f"seed{seed}-noisy.csv", 0.5e-3, seed)
    run = load_run(noisy)
    error = None
    try:
        res = fit_line(run, Params())
    except UsageError as exc:
        error = str(exc)
        res = fit_line(run, Params(), ("M0_n_m", "k_n_m_s"))
    est = {e.name: (e.value, e.low, e.high, e.status) for e in res.estimates}
    return SeedOutcome(seed, rig, est, res.problems, error)
