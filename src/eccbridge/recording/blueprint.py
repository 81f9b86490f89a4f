"""The default layout of an eccbridge recording in the Rerun viewer.

Sent with the recording (``default_blueprint``) so that a first open shows the drawing of the rig
next to the plots that explain it, instead of the viewer's guess (one view per entity, which
with a dozen series is a wall of tiny plots). A user's own layout, once changed, wins.
"""

from __future__ import annotations

from collections.abc import Sequence

import rerun.blueprint as rrb

# Entity paths: shared by the live logger, replay and simulate, so one layout fits them all.
RIG = "rig"
META = "meta"
SPEED = "telemetry/speed"
ANGLE = "telemetry/angle"
DUTY = "telemetry/duty"
ENCODER = "telemetry/encoder"
FLAGS = "telemetry/flags"
MODE = "telemetry/mode"
DISPLACEMENT = "truth/displacement"
HEADING = "truth/heading"
TRUE_ANGLE = "truth/angle"
TRUE_SPEED = "truth/speed"
VELOCITY = "truth/velocity"
FORCE = "truth/force"
TORQUE = "truth/torque"
CONTACT = "truth/contact"


def default_blueprint(*, extra_left: Sequence[rrb.View] = ()) -> rrb.Blueprint:
    """Drawing and metadata on the left; speeds, duties, displacement and forces on the right.

    The less used series (angles, encoder counts, status flags and modes, heading, contact) sit
    in tabs under the main plots, so every series is one click away and none is squeezed.
    ``extra_left`` views (the camera's, :mod:`eccbridge.vision.rerun_view`) go under the drawing.
    """
    left = rrb.Vertical(
        rrb.Spatial2DView(origin=RIG, name="rig (top view, dials: true wheel angles)"),
        *extra_left,
        rrb.TextDocumentView(origin=META, name="metadata"),
        row_shares=[3, *([3] * len(extra_left)), 1],
    )
    right = rrb.Vertical(
        rrb.TimeSeriesView(
            origin="/", contents=[f"{SPEED}/**", f"{TRUE_SPEED}/**"], name="wheel speed (rad/s)"
        ),
        rrb.TimeSeriesView(origin=DUTY, name="duty"),
        rrb.TimeSeriesView(
            origin="/", contents=[f"{DISPLACEMENT}/**", f"{VELOCITY}/**"], name="body (m, m/s)"
        ),
        rrb.TimeSeriesView(origin="/", contents=[f"{FORCE}/**", f"{TORQUE}/**"], name="forces"),
        rrb.Tabs(
            rrb.TimeSeriesView(
                origin="/", contents=[f"{ANGLE}/**", f"{TRUE_ANGLE}/**"], name="wheel angle (rad)"
            ),
            rrb.TimeSeriesView(origin=ENCODER, name="encoder counts"),
            rrb.TimeSeriesView(
                origin="/", contents=[f"{FLAGS}/**", f"{MODE}/**"], name="flags and modes"
            ),
            rrb.TimeSeriesView(
                origin="/", contents=[f"{HEADING}/**", f"{CONTACT}/**"], name="heading, contact"
            ),
        ),
        row_shares=[2, 1, 2, 2, 2],
    )
    return rrb.Blueprint(
        rrb.Horizontal(left, right, column_shares=[2, 3]),
        rrb.BlueprintPanel(state="collapsed"),
        rrb.SelectionPanel(state="collapsed"),
        collapse_panels=False,
    )
