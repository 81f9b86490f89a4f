"""The same signals as the Rerun recording, as MCAP: ``--mcap FILE`` (the ``mcap`` extra).

MCAP is the container Foxglove opens directly and ROS 2's bag tools read (``ros2 bag info``).
Messages are JSON with a JSON schema per channel (``jsonschema``/``json``), which Foxglove plots
without any plug-in; the schemas are written from :mod:`eccbridge.recording.columns`, so a field
has the CSV column's name, type and unit (in its description). Channels:

============  =======================  ===================================================
topic         schema                   one message per
============  =======================  ===================================================
/telemetry    eccbridge.Telemetry      telemetry sample (the CSV's columns)
/truth        eccbridge.GroundTruth    sample with ground truth (pose, true angles, forces)
/pose         foxglove.PoseInFrame     sample with a pose (Foxglove's 3D panel shows it)
/model        eccbridge.LineModel      output sample of ``eccbridge simulate``
/camera       eccbridge.CameraPose     frame of ``eccbridge track`` (found or not)
/camera_pose  foxglove.PoseInFrame     frame of ``eccbridge track`` in which the case was found
============  =======================  ===================================================

The recording's metadata (port, firmware, command, profile ...) is an MCAP metadata record named
``eccbridge``. Times: a live run's ``log_time`` is the host's clock when the sample arrived (so
MCAP tools line the run up with other recordings of this computer), device time is the ``t_s``
field; ``simulate``, ``replay`` and ``track`` have no wall clock, so their ``log_time`` is device
time (from the Unix epoch). Non-finite numbers are ``null`` (JSON has no NaN).

A file is readable only once :meth:`McapFile.finish` wrote its summary and footer (a file cut
short makes ``make_reader(...).iter_messages()`` fail, notes/mcap.md), so the CLI finishes it on
every way out, as it closes the Rerun stream. From Python::

    from eccbridge.recording.mcap_writer import McapLogger

    with Rig.open("sim://") as rig, McapLogger(Path("run.mcap"), {"note": "test"}) as mcap:
        rig.add_listener(mcap)
        ...
        rig.remove_listener(mcap)
"""

from __future__ import annotations

import json
import math
from collections.abc import Iterable, Mapping, Sequence
from pathlib import Path
from typing import IO, Any

from eccbridge import __version__
from eccbridge.errors import UsageError
from eccbridge.recording.columns import (
    CAMERA,
    MODEL,
    POSE,
    TELEMETRY,
    TRUTH_EXTRA,
    WALL,
    Column,
    Columns,
    samples_to_columns,
)
from eccbridge.recording.worker import BatchWorker
from eccbridge.rig.samples import Sample

_TRUTH = (TELEMETRY[0], *POSE, *TRUTH_EXTRA)
_EXTRA_NOTE = "install it with: pip install 'eccbridge[mcap]'"


def _json_type(column: Column) -> Any:
    if column.dtype == "str":
        return {"type": "string"}
    kind = "integer" if column.dtype == "int64" else "number"
    return {"type": [kind, "null"]}


def json_schema(title: str, columns: Sequence[Column], required: Iterable[str]) -> bytes:
    """A JSON schema (draft 2020-12) of an object with a field per column."""
    props = {}
    for c in columns:
        unit = f" [{c.unit}]" if c.unit and c.unit not in ("1", "bits") else ""
        props[c.name] = {**_json_type(c), "description": f"{c.meaning}{unit}"}
    schema = {
        "$schema": "https://json-schema.org/draft/2020-12/schema",
        "title": title,
        "type": "object",
        "properties": props,
        "required": list(required),
    }
    return json.dumps(schema).encode()


_POSE_SCHEMA = json.dumps({
    "$schema": "https://json-schema.org/draft/2020-12/schema",
    "title": "foxglove.PoseInFrame",
    "description": "The case's pose on the plane, in Foxglove's schema",
    "type": "object",
    "properties": {
        "timestamp": {"type": "object", "properties": {
            "sec": {"type": "integer"}, "nsec": {"type": "integer"}}},
        "frame_id": {"type": "string"},
        "pose": {"type": "object", "properties": {
            "position": {"type": "object", "properties": {
                "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"}}},
            "orientation": {"type": "object", "properties": {
                "x": {"type": "number"}, "y": {"type": "number"}, "z": {"type": "number"},
                "w": {"type": "number"}}},
        }},
    },
}).encode()  # fmt: skip

CHANNELS: dict[str, tuple[str, bytes]] = {
    "/telemetry": ("eccbridge.Telemetry", json_schema(
        "eccbridge.Telemetry", TELEMETRY, (c.name for c in TELEMETRY))),
    "/truth": ("eccbridge.GroundTruth", json_schema(
        "eccbridge.GroundTruth", _TRUTH, ("t_s", "x_m", "y_m", "theta_rad"))),
    "/pose": ("foxglove.PoseInFrame", _POSE_SCHEMA),
    "/model": ("eccbridge.LineModel", json_schema(
        "eccbridge.LineModel", MODEL, (c.name for c in MODEL))),
    "/camera": ("eccbridge.CameraPose", json_schema(
        "eccbridge.CameraPose", CAMERA, ("t_s", "frame"))),
    "/camera_pose": ("foxglove.PoseInFrame", _POSE_SCHEMA),
}  # fmt: skip
"""topic -> (schema name, JSON schema)."""


def _finite(value: Any) -> Any:
    return value if not isinstance(value, float) or math.isfinite(value) else None


def _rows(cols: Columns, names: Sequence[str]) -> list[dict[str, Any]]:
    present = [n for n in names if n in cols]
    lists = [cols[n].tolist() for n in present]
    return [
        {n: _finite(v) for n, v in zip(present, row, strict=True)}
        for row in zip(*lists, strict=True)
    ]


def _pose(x: float, y: float, theta: float, t_ns: int) -> dict[str, Any]:
    half = theta / 2.0
    return {
        "timestamp": {"sec": t_ns // 1_000_000_000, "nsec": t_ns % 1_000_000_000},
        "frame_id": "plane",
        "pose": {
            "position": {"x": x, "y": y, "z": 0.0},
            "orientation": {"x": 0.0, "y": 0.0, "z": math.sin(half), "w": math.cos(half)},
        },
    }


def require_extra() -> None:
    """Raise a :class:`UsageError` naming the extra unless the ``mcap`` package is installed."""
    try:
        import mcap.writer  # noqa: F401
    except ImportError:
        raise UsageError(f"--mcap needs the mcap extra: {_EXTRA_NOTE}") from None


class McapFile:
    """An MCAP file of one run or trajectory; :meth:`finish` (idempotent) makes it readable.

    Opening needs the ``mcap`` package (the ``mcap`` extra) and a writable path: either missing
    is a :class:`UsageError` naming it, before anything runs.
    """

    def __init__(self, path: Path, meta: Mapping[str, str] | None = None) -> None:
        require_extra()
        from mcap.writer import Writer

        self.path = path
        try:
            self._fh: IO[bytes] = path.open("wb")
        except OSError as exc:
            raise UsageError(f"cannot write {path}: {exc.strerror or exc}") from None
        self._writer = Writer(self._fh)
        self._writer.start(profile="", library=f"eccbridge {__version__}")
        self._channels: dict[str, int] = {}
        self._sequence = 0
        self.messages = 0
        self._finished = False
        if meta:
            self.add_metadata(meta)

    def add_metadata(self, meta: Mapping[str, str]) -> None:
        """The recording's facts as the metadata record ``eccbridge``."""
        self._writer.add_metadata("eccbridge", {str(k): str(v) for k, v in meta.items()})

    def _channel(self, topic: str) -> int:
        cid = self._channels.get(topic)
        if cid is None:
            name, schema = CHANNELS[topic]
            sid = self._writer.register_schema(name=name, encoding="jsonschema", data=schema)
            cid = self._writer.register_channel(topic=topic, message_encoding="json", schema_id=sid)
            self._channels[topic] = cid
        return cid

    def _write(self, topic: str, t_ns: int, message: Mapping[str, Any]) -> None:
        self._sequence += 1
        self._writer.add_message(
            channel_id=self._channel(topic),
            log_time=t_ns,
            publish_time=t_ns,
            sequence=self._sequence,
            data=json.dumps(message, allow_nan=False).encode(),
        )
        self.messages += 1

    def _times_ns(self, cols: Columns) -> list[int]:
        base = cols[WALL] if WALL in cols else cols["t_s"]
        # MCAP's times are unsigned: a tracked frame from before the run's device time zero
        # (its t_s field keeps the negative time) is logged at the epoch.
        return [max(0, round(t * 1e9)) for t in base.tolist()]

    def write_run(self, cols: Columns) -> None:
        """A batch of telemetry in the CSV's column names (plus truth and ``wall_s``)."""
        times = self._times_ns(cols)
        telemetry = _rows(cols, [c.name for c in TELEMETRY])
        truth = _rows(cols, [c.name for c in _TRUTH]) if "x_m" in cols else [None] * len(times)
        for t_ns, tel, tru in zip(times, telemetry, truth, strict=True):
            self._write("/telemetry", t_ns, tel)
            if tru is None or tru["x_m"] is None:
                continue  # no ground truth for this sample (lost, or none)
            self._write("/truth", t_ns, tru)
            if tru["y_m"] is not None and tru["theta_rad"] is not None:
                self._write("/pose", t_ns, _pose(tru["x_m"], tru["y_m"], tru["theta_rad"], t_ns))

    def write_model(self, cols: Columns) -> None:
        """A batch of the line model's trajectory (``eccbridge simulate``'s columns)."""
        times = self._times_ns(cols)
        for t_ns, row in zip(times, _rows(cols, [c.name for c in MODEL]), strict=True):
            self._write("/model", t_ns, row)
            self._write("/pose", t_ns, _pose(row["x_m"] or 0.0, 0.0, 0.0, t_ns))

    def write_camera(self, cols: Columns) -> None:
        """A batch of tracked frames (:data:`~eccbridge.recording.columns.CAMERA`'s columns)."""
        times = self._times_ns(cols)
        for t_ns, row in zip(times, _rows(cols, [c.name for c in CAMERA]), strict=True):
            self._write("/camera", t_ns, row)
            x, y, theta = row["x_m"], row["y_m"], row["theta_rad"]
            if x is not None and y is not None and theta is not None:
                self._write("/camera_pose", t_ns, _pose(x, y, theta, t_ns))

    def finish(self) -> None:
        """Write the summary and footer and close the file (the file is readable after)."""
        if self._finished:
            return
        self._finished = True
        try:
            self._writer.finish()  # type: ignore[no-untyped-call]  # mcap leaves it untyped
        finally:
            self._fh.close()


class McapLogger(BatchWorker):
    """A rig listener that writes telemetry to an MCAP file from a worker thread.

    The same hand-over as the Rerun logger (:class:`~eccbridge.recording.worker.BatchWorker`):
    :meth:`close` (or leaving a ``with`` block) finishes the file; errors are kept in
    :attr:`error` for the caller to report as a warning.
    """

    def __init__(
        self, path: Path, meta: Mapping[str, str] | None = None, *, interval_s: float = 0.1
    ) -> None:
        self.file = McapFile(path, meta)
        super().__init__(name="eccbridge-mcap", interval_s=interval_s)

    def handle(self, samples: list[Sample], wall_s: list[float]) -> None:
        self.file.write_run(samples_to_columns(samples, wall_s))

    def finish(self) -> None:
        self.file.finish()
