"""The dependency-free SVG plotter: valid XML, axes, ticks, series, legend."""

from __future__ import annotations

import math
import xml.etree.ElementTree as ET
from pathlib import Path

import pytest
from hypothesis import assume, given
from hypothesis import strategies as st

from eccbridge.plotting.svg import Series, format_tick, line_plot, nice_ticks, write_svg

NS = "{http://www.w3.org/2000/svg}"


def _parse(svg: str) -> ET.Element:
    return ET.fromstring(svg)


def test_plot_structure(tmp_path: Path) -> None:
    xs = [i / 10 for i in range(101)]
    svg = line_plot(
        [
            Series("sin <a>", xs, [math.sin(x) for x in xs]),
            Series("cos", xs, [math.cos(x) for x in xs]),
        ],
        title="Two & more",
        xlabel="t (s)",
        ylabel="y",
    )
    root = _parse(svg)
    assert root.tag == f"{NS}svg"
    lines = root.findall(f"{NS}polyline")
    assert len(lines) == 2
    assert lines[0].get("stroke") != lines[1].get("stroke")
    texts = [t.text for t in root.iter(f"{NS}text")]
    assert "sin <a>" in texts and "cos" in texts and "Two & more" in texts
    assert "t (s)" in texts and "y" in texts
    assert "10" in texts and "0" in texts  # x ticks at round values
    out = tmp_path / "sub" / "p.svg"
    write_svg(out, svg)
    assert out.read_text(encoding="utf-8") == svg


def test_points_map_inside_the_axes() -> None:
    svg = line_plot([Series("", [0.0, 1.0], [0.0, 1.0])], width=400, height=300, legend="none")
    root = _parse(svg)
    frame = next(r for r in root.findall(f"{NS}rect") if r.get("fill") == "none")
    x0, y0 = float(frame.get("x", "0")), float(frame.get("y", "0"))
    w, h = float(frame.get("width", "0")), float(frame.get("height", "0"))
    pts = [
        tuple(map(float, p.split(",")))
        for p in root.findall(f"{NS}polyline")[0].get("points", "").split()
    ]
    # (0, 0) is the lower left corner and (1, 1) the upper right one: ticks fit the data range
    assert pts[0] == pytest.approx((x0, y0 + h), abs=0.01)
    assert pts[1] == pytest.approx((x0 + w, y0), abs=0.01)


def test_nan_breaks_the_line() -> None:
    svg = line_plot([Series("gap", [0, 1, 2, 3, 4], [0, 1, math.nan, 1, 0])])
    assert len(_parse(svg).findall(f"{NS}polyline")) == 2


def test_markers_and_dashes() -> None:
    svg = line_plot([Series("m", [0, 1, 2], [1, 2, 1], markers=True, dash="4 2")])
    root = _parse(svg)
    assert len(root.findall(f"{NS}circle")) == 3
    assert root.findall(f"{NS}polyline")[0].get("stroke-dasharray") == "4 2"


def test_bad_input() -> None:
    with pytest.raises(ValueError, match="at least one"):
        line_plot([])
    with pytest.raises(ValueError, match="x values"):
        Series("bad", [1, 2], [1])
    with pytest.raises(ValueError, match="legend"):
        line_plot([Series("a", [0, 1], [0, 1])], legend="middle")


@given(
    st.floats(min_value=-1e6, max_value=1e6),
    st.floats(min_value=1e-6, max_value=1e6),
)
def test_nice_ticks(lo: float, span: float) -> None:
    assume(span > 1e-6 * max(1.0, abs(lo)))  # ranges resolvable in floats
    hi = lo + span
    ticks = nice_ticks(lo, hi)
    assert 2 <= len(ticks) <= 13
    if len(ticks) >= 2:
        step = ticks[1] - ticks[0]
        mantissa = step / 10 ** math.floor(math.log10(step))
        assert min(abs(mantissa - m) for m in (1, 2, 2.5, 5, 10)) < 1e-6
        assert all(lo - 1e-9 * step <= t <= hi + 1e-9 * step for t in ticks)


def test_format_tick() -> None:
    assert format_tick(0.5, 0.5) == "0.5"
    assert format_tick(-0.25, 0.05) == "\u22120.25"
    assert format_tick(2.0, 1.0) == "2"
    assert format_tick(0.0, 0.1) == "0"
