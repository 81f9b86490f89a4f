"""``eccbridge replay``: a CSV of run or simulate becomes a recording with the same entities."""

from __future__ import annotations

from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest
import rerun as rr
import rerun_readback as rb
from click.testing import CliRunner

from eccbridge.cli import main, replay, simulate


@pytest.fixture(autouse=True)
def strict() -> Iterator[None]:
    rr.set_strict_mode(True)
    yield
    rr.set_strict_mode(False)


def invoke(*args: str) -> tuple[int, str, str]:
    result = CliRunner().invoke(main, list(args))
    return result.exit_code, result.stdout, result.stderr


def test_replay_of_a_run_csv_matches_it(tmp_path: Path) -> None:
    csv_path = tmp_path / "run.csv"
    code, _, err = invoke(
        "run", "--port", "sim://?lockstep=1", "--profile", "w0=duty:-1@2rev;w1=speed:6@1s",
        "--csv", str(csv_path), "--no-progress",
    )  # fmt: skip
    assert code == 0, err
    code, out, err = invoke("replay", str(csv_path))
    rrd = tmp_path / "run.rrd"  # the default: next to the CSV
    assert code == 0, err
    c = rb.read_csv(csv_path)
    assert out.strip() == f"replayed {c['t_s'].size} rows of a run CSV to {rrd}"
    assert rb.verify(rrd).returncode == 0
    s = rb.read(rrd)
    w1 = s["/telemetry/speed/w1"]
    np.testing.assert_allclose(w1.t_ns / 1e9, c["t_s"], atol=1e-6)
    np.testing.assert_allclose(w1.array(), np.column_stack((c["w1_rad_s"], c["sp1_rad_s"])))
    enc = s["/telemetry/encoder"].array()
    np.testing.assert_array_equal(enc, np.column_stack((c["enc0"], c["enc1"])))
    disp = s["/truth/displacement"].array()
    np.testing.assert_allclose(disp[:, 0], c["x_m"] - c["x_m"][0], atol=1e-12)
    # No true angles in a CSV: the dials come from the encoder counts.
    assert "/truth/angle" not in s
    points = rb.read(rrd, "Points2D:positions")["/rig/body"]  # 4 feet and 2 masses
    assert points.t_ns.size > 10 and all(len(v) == 6 for v in points.values)
    assert "CSV of run" in rb.statics(rrd)["/meta"]["TextDocument:text"][0][0]
    assert "wheel speed (rad/s)" in rb.blueprint_text(rrd)


def test_replay_of_a_simulate_csv_matches_it(tmp_path: Path) -> None:
    csv_path, rrd = tmp_path / "sim.csv", tmp_path / "other.rrd"
    code, _, err = invoke("simulate", "--duration", "1", "--csv", str(csv_path))
    assert code == 0, err
    code, _, err = invoke("replay", str(csv_path), "--save", str(rrd))
    assert code == 0, err
    assert rb.verify(rrd).returncode == 0
    c = rb.read_csv(csv_path)
    s = rb.read(rrd)
    omega = s["/truth/speed"]
    np.testing.assert_allclose(omega.t_ns / 1e9, c["t_s"], atol=1e-9)
    np.testing.assert_allclose(omega.array()[:, 0], c["omega_rad_s"], rtol=1e-15)
    contact = s["/truth/contact"].array()[:, 0]
    modes = csv_path.read_text().splitlines()[1:]
    np.testing.assert_array_equal(contact, [m.endswith(",slip") for m in modes])
    assert 0 < contact.sum() < contact.size  # both stick and slip occur in the paper's run


def test_simulate_columns_are_the_ones_replay_knows() -> None:
    assert replay.SIMULATE_COLUMNS == simulate.CSV_COLUMNS


@pytest.mark.parametrize(
    ("content", "message"),
    [
        (None, "cannot read"),
        ("a,b,c\n1,2,3\n", "is not a CSV of eccbridge run or simulate"),
        (b"\x89PNG\r\n\x1a\n\xff\xfe", "is not a CSV of eccbridge run or simulate"),
        ("t_s,x_m,v_m_s,phi_rad,omega_rad_s,N_n,F_n,M_n_m,mode\n0,0,0,0,0,x,0,0,stick\n",
         ":2: N_n is not a number"),
        ("t_s,x_m,v_m_s,phi_rad,omega_rad_s,N_n,F_n,M_n_m,mode\n", "has a header but no rows"),
    ],
)  # fmt: skip
def test_bad_inputs_are_one_line_and_exit_2(
    tmp_path: Path, content: str | bytes | None, message: str
) -> None:
    path = tmp_path / "in.csv"
    if isinstance(content, bytes):
        path.write_bytes(content)
    elif content is not None:
        path.write_text(content)
    code, out, err = invoke("replay", str(path), "--save", str(tmp_path / "out.rrd"))
    assert code == 2 and out == ""
    assert err.startswith("eccbridge: error: ") and err.count("\n") == 1 and message in err, err
