"""``eccbridge simulate``: defaults, options, CSV output, and one-line errors with exit code 2."""

from __future__ import annotations

import csv
import io
import subprocess
import sys
from pathlib import Path

import pytest
from click.testing import CliRunner

from eccbridge.cli import main
from sim_backend.model.line import simulate
from sim_backend.model.params import Params


def _run(*args: str) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, ["simulate", *args])
    return res.exit_code, res.stdout, res.stderr


def test_csv_to_stdout_matches_the_model() -> None:
    code, out, err = _run("--duration", "2", "--rate", "50", "--csv", "-")
    assert code == 0, err
    rows = list(csv.DictReader(io.StringIO(out)))
    assert len(rows) == 101
    header = out.splitlines()[0].split(",")
    for col in ("t_s", "x_m", "v_m_s", "phi_rad", "omega_rad_s", "N_n", "F_n", "mode"):
        assert col in header
    assert {r["mode"] for r in rows} == {"stick", "slip"}
    ref = simulate(Params(), 2.0, rate_hz=50.0)
    assert [float(r["x_m"]) for r in rows] == ref.x_m
    assert float(rows[-1]["t_s"]) == pytest.approx(2.0)
    assert "simulated 2 s" in err and "stick" in err
    assert len(err.strip().splitlines()) == 1


def test_csv_to_file_and_options(tmp_path: Path) -> None:
    target = tmp_path / "run.csv"
    toml = tmp_path / "p.toml"
    toml.write_text("mu = 0.5\nm_kg = 1.5\n", encoding="utf-8")
    code, out, err = _run(
        "--duration", "1", "--params", str(toml), "--param", "mu=0.4", "--mu", "0.35",
        "--duty", "0.9", "--csv", str(target),
    )  # fmt: skip
    assert code == 0, err
    assert out == ""
    assert "mu = 0.35" in err and "duty = 0.9" in err
    rows = list(csv.DictReader(target.open(encoding="utf-8")))
    ref = simulate(Params(mu=0.35, m_kg=1.5), 1.0, duty=0.9, rate_hz=100.0)
    assert [float(r["phi_rad"]) for r in rows] == ref.phi_rad


def test_summary_without_csv() -> None:
    code, out, err = _run("--duration", "0.5")
    assert code == 0 and out == ""
    assert err.startswith("simulated 0.5 s")


@pytest.mark.parametrize(
    ("args", "fragment"),
    [
        (["--param", "mass=2"], "unknown parameter 'mass'"),
        (["--param", "m_kg=-1"], "m_kg must be > 0"),
        (["--param", "a_m=-0.01"], "a_m must be > 0"),
        (["--mu", "-0.1"], "mu must be >= 0"),
        (["--duration", "0"], "'--duration': must be > 0"),
        (["--duration", "-3"], "'--duration': must be > 0"),
        (["--duration", "nan"], "'--duration': 'nan' is not a finite number"),
        (["--duration", "ten"], "'ten' is not a valid float"),
        (["--mu", "abc"], "'abc' is not a valid float"),
        (["--param", "m_kg=heavy"], "'heavy' is not a number"),
        (["--param", "m_kg"], "expected NAME=VALUE"),
        (["--duty", "3"], "duty must be in [-1, 1]"),
        (["--rate", "0"], "'--rate': must be > 0"),
        (["--rate", "inf"], "'--rate': 'inf' is not a finite number"),
        (["--frobnicate"], "No such option"),
    ],
)
def test_bad_input_is_one_line_and_exit_2(args: list[str], fragment: str) -> None:
    code, out, err = _run(*args)
    assert code == 2
    assert out == ""
    lines = err.strip().splitlines()
    assert len(lines) == 1, err
    assert lines[0].startswith("eccbridge: error: ")
    assert fragment in lines[0]


def test_broken_toml(tmp_path: Path) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("mu = = 3\n", encoding="utf-8")
    code, _out, err = _run("--params", str(bad))
    assert code == 2
    assert err.startswith("eccbridge: error: parameter file") and "not valid TOML" in err
    code, _out, err = _run("--params", str(tmp_path / "missing.toml"))
    assert code == 2 and "cannot read" in err


def test_model_limit_is_one_line() -> None:
    code, _out, err = _run("--param", "M0_n_m=2", "--duration", "2")
    assert code == 6
    assert len(err.strip().splitlines()) == 1
    assert "lift off" in err and "t = " in err


def test_real_process_prints_no_traceback() -> None:
    proc = subprocess.run(
        [sys.executable, "-c", "from eccbridge.cli import main; main()", "simulate",
         "--duration", "nope"],
        capture_output=True, text=True, timeout=60, check=False,
    )  # fmt: skip
    assert proc.returncode == 2
    assert "Traceback" not in proc.stderr
    assert proc.stderr.strip().startswith("eccbridge: error:")
