"""The planar controllers' motion table, built from the planar model (see
:mod:`eccbridge.control.motion` for what the table holds and why).

For each primitive the model runs one wheel from rest at its duty for a few revolutions in 1 ms
steps, as the device applies duties, and snapshots the state at every bin boundary of the wheel's
angle. From each snapshot a copy of the rig runs on with both motors cut until the body is still
(``coast_s``): the body-frame motion from the snapshot to rest is that bin's coast; a
:class:`~sim_backend.model.errors.ModelError` there (a lifted foot) marks the bin unsafe. The
motion over the last revolution is ``per_rev``. Tables are kept in the cache directory
(``$ECCBRIDGE_CACHE_DIR``, as the native builds), keyed by the parameters, the settings and the
model's source, so a command pays the few seconds once per surface.
"""

from __future__ import annotations

import hashlib
import itertools
import json
import math
import os
import urllib.parse
from collections.abc import Iterable
from dataclasses import dataclass
from pathlib import Path

import sim_backend.model as model_pkg
from eccbridge.control.motion import TAU, Motion, MotionTable, PrimitiveModel
from eccbridge.errors import UsageError
from sim_backend.model.errors import ModelError
from sim_backend.model.planar import PlanarMode, PlanarRig, PlanarState
from sim_backend.model.planar_params import PLANAR_SPEC, PlanarParams

STEP_S = 0.001
"""The device's control period: duties change at most this often."""
TABLE_VERSION = 2
ADVANCE_STEPS = 100_000
"""Each advance's step budget, always given: the native engine of the model this was written
against treats an advance without one, at the duties it already has, as a budget of 0 (a
rig's first advance with both motors off fails at its first step; reported to the model)."""


@dataclass(frozen=True, slots=True)
class TableSettings:
    """How the table is built: the primitives' duties and the resolution."""

    drive_duty: float = 1.0
    turn_duty: float = 0.9
    """Below full duty: at 1.0 a cut of the transversal wheel near 120 degrees lifts a foot."""
    bins_per_rev: int = 24
    revolutions: int = 2
    coast_s: float = 1.0
    """At most this long after a cut; a coast ends earlier once the body sticks and no wheel
    swings more than 30 degrees."""

    def __post_init__(self) -> None:
        for name, value in (("drive duty", self.drive_duty), ("turn duty", self.turn_duty)):
            if not (math.isfinite(value) and 0.0 < value <= 1.0):
                raise UsageError(f"motion table: the {name} must be in (0, 1], got {value:g}")
        if not 4 <= self.bins_per_rev <= 360 or self.revolutions < 2 or not self.coast_s > 0:
            raise UsageError("motion table: bins_per_rev in 4..360, revolutions >= 2, coast_s > 0")

    def duties(self) -> dict[str, tuple[float, float]]:
        """Each primitive's duties; negative duty (phi decreasing) moves the case forward."""
        d, t = self.drive_duty, self.turn_duty
        return {"forward": (-d, 0.0), "back": (d, 0.0), "left": (0.0, -t), "right": (0.0, t)}


def body_motion(start: PlanarState, end: PlanarState) -> Motion:
    """The motion from ``start`` to ``end`` in the body frame at ``start``."""
    c, s = math.cos(start.theta_rad), math.sin(start.theta_rad)
    dx, dy = end.x_m - start.x_m, end.y_m - start.y_m
    return Motion(c * dx + s * dy, -s * dx + c * dy, end.theta_rad - start.theta_rad)


COAST_STEP_S = 0.01
SWING_DONE_RAD = math.radians(30.0)
"""A wheel swinging less than this about the bottom cannot slide the body any more."""


def _swinging(params: PlanarParams, st: PlanarState) -> bool:
    """Whether either wheel still has the energy of a swing above :data:`SWING_DONE_RAD`."""
    limit = 1.0 - math.cos(SWING_DONE_RAD)
    for a, phi, omega in ((params.a1_m, st.phi1_rad, st.omega1_rad_s),
                          (params.a2_m, st.phi2_rad, st.omega2_rad_s)):  # fmt: skip
        # energy per (m g a): height above the bottom plus kinetic
        if 1.0 - math.cos(phi) + a * omega * omega / (2.0 * params.g_m_s2) > limit:
            return True
    return False


def _coast(params: PlanarParams, snap: PlanarState, coast_s: float) -> tuple[Motion, bool]:
    """The motion from ``snap`` to rest with both motors cut, and whether the model left."""
    rig = PlanarRig(params, snap)
    st = snap
    try:
        for _ in range(math.ceil(coast_s / COAST_STEP_S)):
            st = rig.advance(COAST_STEP_S, 0.0, 0.0, max_steps=ADVANCE_STEPS)
            if st.mode is PlanarMode.STICK and not _swinging(params, st):
                break
    except ModelError:
        return body_motion(snap, rig.state), True
    return body_motion(snap, st), False


def build_primitive(
    params: PlanarParams, name: str, duties: tuple[float, float], settings: TableSettings
) -> PrimitiveModel:
    """One primitive's row of the table (module notes)."""
    d0, d1 = duties
    wheel = 0 if d0 != 0.0 else 1
    n = settings.bins_per_rev
    total = n * settings.revolutions
    rig = PlanarRig(params)
    st = rig.state
    snaps: list[PlanarState] = []
    limit_s = 60.0
    try:
        while len(snaps) <= total:
            turned = abs(st.phi1_rad if wheel == 0 else st.phi2_rad)
            if turned >= len(snaps) * TAU / n:
                snaps.append(st)
                continue
            if st.t_s > limit_s:
                raise UsageError(
                    f"motion table: primitive {name} (duty {d0:g}, {d1:g}) does not turn its "
                    f"wheel {settings.revolutions} times in {limit_s:g} s"
                )
            st = rig.advance(STEP_S, d0, d1, max_steps=ADVANCE_STEPS)
    except ModelError as exc:
        raise UsageError(f"motion table: primitive {name} leaves the model: {exc}") from None
    coasts = [_coast(params, s, settings.coast_s) for s in snaps[:total]]
    return PrimitiveModel(
        name,
        d0,
        d1,
        body_motion(snaps[total - n], snaps[total]),
        tuple(m for m, _ in coasts),
        tuple(body_motion(a, b) for a, b in itertools.pairwise(snaps[: total + 1])),
        tuple(u for _, u in coasts),
        n,
    )


def build_motion_table(
    params: PlanarParams, settings: TableSettings | None = None, *, cache: bool = True
) -> MotionTable:
    """The motion table of the rig ``params`` (cached; module notes)."""
    s = settings or TableSettings()
    path = _cache_path(params, s) if cache else None
    if path is not None and path.is_file():
        try:
            return _from_json(json.loads(path.read_text()))
        except (ValueError, KeyError, TypeError, UsageError):
            pass  # a damaged cache entry is rebuilt
    prims = {name: build_primitive(params, name, duties, s) for name, duties in s.duties().items()}
    table = MotionTable(prims, f"planar model, mu {params.mu:g}, {s.bins_per_rev} bins/rev")
    if path is not None:
        path.parent.mkdir(parents=True, exist_ok=True)
        tmp = path.with_suffix(f".{os.getpid()}.tmp")
        tmp.write_text(json.dumps(_to_json(table)))
        os.replace(tmp, path)
    return table


def _cache_path(params: PlanarParams, s: TableSettings) -> Path:
    env = os.environ.get("ECCBRIDGE_CACHE_DIR")
    xdg = os.environ.get("XDG_CACHE_HOME")
    root = Path(env) if env else (Path(xdg) if xdg else Path.home() / ".cache") / "eccbridge"
    h = hashlib.sha256()
    h.update(json.dumps([TABLE_VERSION, params.as_dict(), repr(s)], sort_keys=True).encode())
    src = Path(model_pkg.__file__).parent
    for f in [Path(__file__), *sorted([*src.rglob("*.py"), *src.rglob("*.c")])]:
        h.update(f.read_bytes())  # this builder too: a table a broken build cached is not kept
    return root / f"motion-table-{h.hexdigest()[:16]}.json"


def _to_json(t: MotionTable) -> dict[str, object]:
    def trip(m: Motion) -> list[float]:
        return [m.dx_m, m.dy_m, m.dtheta_rad]

    return {
        "source": t.source,
        "primitives": {
            n: {
                "duty0": p.duty0,
                "duty1": p.duty1,
                "per_rev": trip(p.per_rev),
                "coast": [trip(m) for m in p.coast],
                "steps": [trip(m) for m in p.steps],
                "unsafe": list(p.unsafe),
                "bins_per_rev": p.bins_per_rev,
            }
            for n, p in t.primitives.items()
        },
    }


def _from_json(data: dict[str, object]) -> MotionTable:
    raw = data["primitives"]
    assert isinstance(raw, dict)
    prims = {
        n: PrimitiveModel(
            n,
            float(p["duty0"]),
            float(p["duty1"]),
            Motion(*p["per_rev"]),
            tuple(Motion(*m) for m in p["coast"]),
            tuple(Motion(*m) for m in p["steps"]),
            tuple(bool(u) for u in p["unsafe"]),
            int(p["bins_per_rev"]),
        )
        for n, p in raw.items()
    }
    return MotionTable(prims, str(data["source"]))


def params_for_port(port: str, overrides: Iterable[str] = ()) -> PlanarParams:
    """The planar parameters to predict with for ``port``: a ``sim://`` URL's own model
    parameters (``mu=...`` and the other :class:`PlanarParams` names in its query), then the
    ``NAME=VALUE`` overrides; for a real port the defaults and the overrides."""
    values: dict[str, float] = {}
    split = urllib.parse.urlsplit(port)
    if split.scheme == "sim":
        for name, text in urllib.parse.parse_qsl(split.query):
            if name in PLANAR_SPEC:
                try:
                    values[name] = float(text)
                except ValueError:
                    raise UsageError(f"{port}: {name}={text!r} is not a number") from None
    return PlanarParams().with_values(**values).with_overrides(overrides)
