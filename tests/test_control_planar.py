"""Steering in the plane: the motion table, the planner, and goto/follow on the simulated rig.

The must-hold cases of issue 19 run on the lockstep planar rig at Table 2's mu 0.31 and 0.35,
and are judged on the device's own ground truth (every sample recorded), not on what the
controller believes.
"""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from eccbridge import protocol as p
from eccbridge.control.follow import CrossTrack, follow
from eccbridge.control.loop import STOPPED, Pose, Tick, WheelCommand
from eccbridge.control.motion import (
    Motion,
    MotionTable,
    PrimitiveModel,
    apply_motion,
    load_motion_table,
)
from eccbridge.control.path import Path as WaypointPath
from eccbridge.control.path import load_path
from eccbridge.control.planar import PlanarGotoController, Planner, goto_pose, wrap
from eccbridge.errors import UsageError
from eccbridge.rig import Rig, Sample
from eccbridge.studies.motion_table import (
    TableSettings,
    build_motion_table,
    build_primitive,
    params_for_port,
)
from sim_backend.model.planar import PlanarRig
from sim_backend.model.planar_params import PlanarParams

SQUARE = WaypointPath(((0.0, 0.0), (0.2, 0.0), (0.2, 0.2), (0.0, 0.2), (0.0, 0.0)), None, "square")


@pytest.fixture(scope="module")
def tables() -> dict[float, MotionTable]:
    return {mu: build_motion_table(PlanarParams(mu=mu)) for mu in (0.31, 0.35)}


class Truths:
    """A listener keeping every ground-truth sample of a run."""

    def __init__(self) -> None:
        self.xy: list[tuple[float, float, float]] = []

    def __call__(self, sample: Sample) -> None:
        g = sample.truth
        if g is not None:
            self.xy.append((g.x_m, g.y_m, g.theta_rad))


# ------------------------------------------------------------------------------ the table


def test_the_table_holds_what_the_model_does(tables: dict[float, MotionTable]) -> None:
    t = tables[0.31]
    fwd, left = t["forward"], t["left"]
    assert fwd.per_rev.dx_m > 0.01 and abs(fwd.per_rev.dy_m) < 1e-9  # straight along the axis
    assert t["back"].per_rev.dx_m == pytest.approx(-fwd.per_rev.dx_m, rel=1e-6)
    cx, cy = left.turn_centre()
    assert -0.12 < cx < -0.07 and 0.01 < cy < 0.05  # behind the centre, on the turn's side
    rx, ry = t["right"].turn_centre()
    assert rx == pytest.approx(cx, abs=1e-6) and ry == pytest.approx(-cy, abs=1e-6)
    # a cut after 2.6 revolutions of the forward drive, redone by hand on the model
    params = PlanarParams(mu=0.31)
    rig = PlanarRig(params)
    st = rig.state
    while abs(st.phi1_rad) < 2.6 * 2 * math.pi:
        st = rig.advance(0.001, fwd.duty0, 0.0)
    x0 = st.x_m
    for _ in range(1000):
        st = rig.advance(0.001, 0.0, 0.0)
    coast = fwd.coast_at(2.6 * 2 * math.pi)
    assert st.x_m - x0 == pytest.approx(coast.dx_m, abs=0.5e-3)


def test_a_cut_that_lifts_a_foot_is_marked_unsafe() -> None:
    params = PlanarParams(mu=0.31)
    full = build_primitive(params, "left", (0.0, -1.0), TableSettings(turn_duty=1.0))
    assert any(full.unsafe), "at full duty a cut near 120 degrees lifts a foot"
    bins = [i for i, u in enumerate(full.unsafe) if u]
    assert not full.safe_at(bins[0] * 2 * math.pi / full.bins_per_rev)
    settled = TableSettings().duties()["left"]
    assert settled == (0.0, -0.9)  # the default turn duty avoids it
    assert not any(build_motion_table(params)["left"].unsafe)


def test_motion_arithmetic() -> None:
    a = Motion(0.1, 0.0, math.pi / 2)
    b = Motion(0.1, 0.0, 0.0)
    ab = a.then(b)
    assert (ab.dx_m, ab.dy_m, ab.dtheta_rad) == pytest.approx((0.1, 0.1, math.pi / 2))
    assert apply_motion(1.0, 0.0, math.pi, Motion(0.1, 0.2, 0.0))[:2] == pytest.approx((0.9, -0.2))
    assert wrap(3 * math.pi) == pytest.approx(math.pi) and wrap(-math.pi / 2) == -math.pi / 2


def test_the_table_reads_back_from_toml(tmp_path: Path, tables: dict[float, MotionTable]) -> None:
    path = tmp_path / "table.toml"
    path.write_text(tables[0.35].to_toml())
    back = load_motion_table(path)
    assert back == tables[0.35]
    path.write_text(tables[0.35].to_toml().replace("[left]", "[lft]"))
    with pytest.raises(UsageError, match=r"no \[left\] table"):
        load_motion_table(path)


def test_a_table_that_turns_the_wrong_way_is_refused(tables: dict[float, MotionTable]) -> None:
    prims = dict(tables[0.31].primitives)
    prims["left"], prims["right"] = prims["right"], prims["left"]
    fixed = {
        name: PrimitiveModel(name, p.duty0, p.duty1, p.per_rev, p.coast, p.steps, p.unsafe,
                             p.bins_per_rev)
        for name, p in prims.items()
    }  # fmt: skip
    with pytest.raises(UsageError, match="primitive left does not turn counter-clockwise"):
        MotionTable(fixed)


def test_a_table_with_no_safe_cut_is_refused(tables: dict[float, MotionTable]) -> None:
    """A controller could never cut such a primitive: the wheel would run until the timeout."""
    left = tables[0.31]["left"]
    with pytest.raises(UsageError, match="primitive left has no wheel angle where a cut is safe"):
        PrimitiveModel("left", left.duty0, left.duty1, left.per_rev, left.coast, left.steps,
                       (True,) * len(left.unsafe), left.bins_per_rev)  # fmt: skip


def test_the_cache_key_covers_the_builder(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    """A table a broken builder cached must not outlive the fix to the builder."""
    from eccbridge.studies import motion_table as mt

    monkeypatch.setenv("ECCBRIDGE_CACHE_DIR", str(tmp_path))
    key = mt._cache_path(PlanarParams(mu=0.31), TableSettings())
    builder = tmp_path / "motion_table.py"
    builder.write_text(Path(mt.__file__).read_text() + "\n# changed\n")
    monkeypatch.setattr(mt, "__file__", str(builder))
    assert mt._cache_path(PlanarParams(mu=0.31), TableSettings()) != key


def test_sim_url_parameters_go_to_the_prediction() -> None:
    p = params_for_port("sim://?lockstep=1&mu=0.35&m1_kg=0.6", ["hc_m=0.02"])
    assert (p.mu, p.m1_kg, p.hc_m) == (0.35, 0.6, 0.02)
    assert params_for_port("/dev/ttyACM0").mu == PlanarParams().mu
    with pytest.raises(UsageError, match="not a number"):
        params_for_port("sim://?mu=abc")


# ------------------------------------------------------------------------------ the planner


def test_plans_end_exactly_at_the_goal(tables: dict[float, MotionTable]) -> None:
    """Executing a plan with the table's turn model (rotations about the turn centres) lands on
    the goal, position and heading, for goals all around."""
    planner = Planner(tables[0.31])
    left, right = tables[0.31]["left"].turn_centre(), tables[0.31]["right"].turn_centre()

    def turn(x: float, y: float, th: float, d: float) -> tuple[float, float, float]:
        cx, cy = left if d > 0 else right
        c0, s0 = math.cos(th), math.sin(th)
        px, py = x + c0 * cx - s0 * cy, y + s0 * cx + c0 * cy  # the centre in the world
        c, s = math.cos(d), math.sin(d)
        return px + c * (x - px) - s * (y - py), py + s * (x - px) + c * (y - py), th + d

    for gx, gy, gh in [(0.15, 0.10, 90.0), (-0.1, 0.05, None), (0.02, -0.2, -135.0),
                       (0.0, 0.0, 180.0), (0.3, 0.0, 0.0)]:  # fmt: skip
        heading = None if gh is None else math.radians(gh)
        plan = planner.plan_to(0.01, -0.02, 0.3, gx, gy, heading)
        x, y, th = turn(0.01, -0.02, 0.3, plan.turn1_rad)
        x, y = x + plan.drive_m * math.cos(th), y + plan.drive_m * math.sin(th)
        x, y, th = turn(x, y, th, plan.turn2_rad)
        assert (x, y) == pytest.approx((gx, gy), abs=1e-6)
        if heading is not None:
            assert wrap(th - heading) == pytest.approx(0.0, abs=1e-9)


# ------------------------------------------------------------------------------ paths


def test_paths_from_csv_and_toml(tmp_path: Path) -> None:
    examples = Path(__file__).resolve().parents[1] / "examples" / "paths"
    csv_path, toml_path = load_path(examples / "square.csv"), load_path(examples / "square.toml")
    assert csv_path.points == SQUARE.points == toml_path.points
    assert csv_path.final_heading_rad is None and toml_path.final_heading_rad == 0.0
    assert SQUARE.length_m == pytest.approx(0.8)
    assert SQUARE.point_at(0.3) == pytest.approx((0.2, 0.1))
    assert SQUARE.distance(0.25, 0.1) == pytest.approx(0.05)
    # progress follows the order: back at the start it is at the end, not at 0
    s = 0.0
    for k in range(1, 81):
        x, y = SQUARE.point_at(k * 0.01)
        s = SQUARE.progress(x, y, s, 0.12)
    assert s == pytest.approx(0.8)
    bad = tmp_path / "bad.csv"
    bad.write_text("x_m,y_m,heading_deg\n0,0,90\n0.1,0,\n")
    with pytest.raises(UsageError, match="only the last waypoint may have a heading"):
        load_path(bad)
    bad.write_text("x,y\n0,0\n")
    with pytest.raises(UsageError, match="needs x_m and y_m columns"):
        load_path(bad)
    bad.write_text("x_m,y_m\n0,0\n0,0\n")
    with pytest.raises(UsageError, match="coincide"):
        load_path(bad)


def test_cross_track_samples_by_distance() -> None:
    ct = CrossTrack(SQUARE)
    for _ in range(100):
        ct.add(0.1, 0.01)  # standing still counts once
    ct.add(0.1, 0.02)
    assert ct.errors == pytest.approx([0.01, 0.02])
    assert ct.rms_m == pytest.approx(math.sqrt((0.01**2 + 0.02**2) / 2))


# ------------------------------------------------------------------------------ on the rig


@pytest.mark.parametrize("mu", [0.31, 0.35])
def test_goto_reaches_a_pose_within_1_cm_and_5_degrees(
    mu: float, tables: dict[float, MotionTable]
) -> None:
    with Rig.open(f"sim://?lockstep=1&mu={mu}") as rig:
        result = goto_pose(rig, 0.15, 0.10, math.radians(90.0), tables[mu])
        rig.sleep(0.3)
        assert rig.latest is not None and rig.latest.truth is not None
        g = rig.latest.truth  # the device's truth after the stop, not the controller's view
        assert math.hypot(g.x_m - 0.15, g.y_m - 0.10) <= 0.01
        assert abs(math.degrees(wrap(g.theta_rad - math.pi / 2))) <= 5.0
        assert rig.latest.duty0 == 0.0 and rig.latest.duty1 == 0.0
        print(f"mu {mu}: {result.distance_m * 1e3:.1f} mm, "
              f"{math.degrees(result.heading_error_rad):+.1f} deg, {result.steps} steps, "
              f"{result.time_s:.1f} s")  # fmt: skip
        assert result.steps >= 2 and result.loop.missed == 0


@pytest.mark.parametrize("mu", [0.31, 0.35])
def test_follow_a_square_with_cross_track_rms_under_15_mm(
    mu: float, tables: dict[float, MotionTable]
) -> None:
    truths = Truths()
    with Rig.open(f"sim://?lockstep=1&mu={mu}") as rig:
        rig.add_listener(truths)
        result = follow(rig, SQUARE, tables[mu])
        rig.remove_listener(truths)
    ct = CrossTrack(SQUARE)
    for x, y, _th in truths.xy:
        ct.add(x, y)
    x, y, _ = truths.xy[-1]
    print(f"mu {mu}: cross-track rms {ct.rms_m * 1e3:.1f} mm, max {ct.max_m * 1e3:.1f} mm, "
          f"{result.time_s:.1f} s")  # fmt: skip
    assert ct.rms_m < 0.015
    assert math.hypot(x, y) <= 0.01  # back at the start: the square's end
    assert len(ct.errors or []) > 120  # the whole 0.8 m was sampled, every 5 mm of travel
    assert result.cross_track_rms_m == pytest.approx(ct.rms_m, rel=0.2)


def _tick(i: int, t: float, pose: Pose) -> Tick:
    tel = p.Telemetry(int(t * 1e6), i, 0, 0, 0.0, 0.0, 0.0, 0.0, 0, 0, 0, 0, 0, 0, 0, 0, 0)
    return Tick(i, t, Sample(t, i, tel), pose)


def test_a_source_that_cannot_tell_stillness_is_judged_by_the_motion(
    tables: dict[float, MotionTable],
) -> None:
    """A camera says nothing of the contact (``still`` None): the body counts as still when
    its pose stops changing, and only then does the next step start."""
    ctl = PlanarGotoController(0.1, 0.0, None, tables[0.31], 1920)
    moving = [ctl(_tick(i, i * 0.02, Pose(i * 0.02, 0.001 * i, 0.0))) for i in range(40)]
    assert all(c == STOPPED for c in moving)  # still creeping: wait
    t0 = 40 * 0.02
    rest = [ctl(_tick(40 + i, t0 + i * 0.02, Pose(t0, 0.039, 0.0))) for i in range(30)]
    started = [c for c in rest if c is not None and c != STOPPED]
    assert started and started[0] == WheelCommand.duty(tables[0.31]["forward"].duty0, 0.0)
    assert rest.index(started[0]) * 0.02 >= ctl.s.settle_s - 0.02  # after the settle time
