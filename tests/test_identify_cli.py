"""``eccbridge fit`` and ``eccbridge compare`` end to end: outputs, files, the twin, surfaces."""

from __future__ import annotations

import json
import tomllib
from pathlib import Path

import pytest
from click.testing import CliRunner
from identify_runs import TrueRig
from rerun_readback import read

from eccbridge.cli import main


def invoke(*args: str, env: dict[str, str] | None = None) -> tuple[int, str, str]:
    res = CliRunner().invoke(main, list(args), env=env)
    return res.exit_code, res.stdout, res.stderr


@pytest.fixture(scope="module")
def fitted(ident_run: tuple[TrueRig, Path], tmp_path_factory: pytest.TempPathFactory) -> dict:
    """One fit with every output asked for."""
    _rig, run = ident_run
    d = tmp_path_factory.mktemp("fit")
    code, out, err = invoke(
        "fit",
        str(run),
        "--no-progress",
        "--report",
        str(d / "report"),
        "--save",
        str(d / "fit.rrd"),
        "--out",
        str(d / "fit.toml"),
    )
    assert code == 0, err
    return {"dir": d, "out": out, "err": err, "run": run}


def test_the_table_gives_value_interval_and_unit(
    fitted: dict, ident_run: tuple[TrueRig, Path]
) -> None:
    rig, _run = ident_run
    lines = fitted["out"].splitlines()
    head = next(i for i, line in enumerate(lines) if line.startswith("parameter"))
    assert lines[head].split() == ["parameter", "value", "95", "%", "interval", "unit"]
    rows = {line.split()[0]: line for line in lines[head + 1 : head + 4]}
    assert set(rows) == {"mu", "M0_n_m", "k_n_m_s"}
    assert rows["M0_n_m"].rstrip().endswith("N*m") and "N*m*s/rad" in rows["k_n_m_s"]
    mu = float(rows["mu"].split()[1])
    assert abs(mu / rig.mu - 1) < 0.02


def test_json_has_the_same_numbers(ident_run: tuple[TrueRig, Path]) -> None:
    rig, run = ident_run
    code, out, err = invoke("fit", str(run), "--no-progress", "--json")
    assert code == 0, err
    doc = json.loads(out)
    est = {p["name"]: p for p in doc["parameters"]}
    for name in ("mu", "M0_n_m", "k_n_m_s"):
        assert est[name]["status"] == "fitted"
        assert est[name]["low"] < est[name]["value"] < est[name]["high"]
        assert abs(est[name]["value"] / getattr(rig, name) - 1) < 0.01
    assert doc["explained"] is True and doc["problems"] == []
    assert doc["agreement"]["rms_x_m"] < 0.001
    assert tomllib.loads(doc["params_toml"])["mu"] == est["mu"]["value"]


def test_the_report_has_the_papers_pictures(fitted: dict) -> None:
    rep = fitted["dir"] / "report"
    md = (rep / "report.md").read_text()
    for name in ("displacement.svg", "per-revolution.svg", "wheel-speed.svg", "residuals.svg"):
        svg = (rep / name).read_text()
        assert svg.startswith("<svg") and "polyline" in svg
        assert f"]({name})" in md
    assert "| `mu` |" in md and "95 % interval" in md


def test_the_recording_overlays_model_and_run(fitted: dict) -> None:
    series = read(fitted["dir"] / "fit.rrd")
    assert "/truth/displacement" in series and "/truth/displacement/model" in series
    meas = series["/truth/displacement"].array()[:, 0]
    model = series["/truth/displacement/model"].array()[:, 0]
    assert abs(meas[-1] - model[-1]) < 0.003  # both from the first measured position
    assert "/truth/angle/model" in series and "/telemetry/angle" in series


def test_the_params_file_makes_a_twin(fitted: dict, tmp_path: Path) -> None:
    toml = fitted["dir"] / "fit.toml"
    values = tomllib.loads(toml.read_text())
    assert set(values) == {"mu", "M0_n_m", "k_n_m_s"}
    code, _out, err = invoke("simulate", "--params", str(toml), "--duration", "1")
    assert code == 0, err
    # the fitted line model, driven by the run's own duty, follows the run
    code, out, err = invoke("compare", str(fitted["run"]), "--params", str(toml), "--json")
    assert code == 0, err
    agree = json.loads(out)["agreement"]
    assert agree["rms_x_m"] < 0.002
    assert abs(agree["final_x_model_m"] - agree["final_x_measured_m"]) < 0.003
    # ... and Table 3 does not
    code, out, _err = invoke("compare", str(fitted["run"]), "--json", "--param", "mu=0.5")
    assert json.loads(out)["agreement"]["rms_x_m"] > 2 * agree["rms_x_m"]


def test_compare_by_the_measured_angle(fitted: dict, tmp_path: Path) -> None:
    toml = fitted["dir"] / "fit.toml"
    code, out, err = invoke(
        "compare",
        str(fitted["run"]),
        "--params",
        str(toml),
        "--drive",
        "angle",
        "--report",
        str(tmp_path / "rep"),
    )
    assert code == 0, err
    assert "prescribed" not in err
    assert "step per revolution" in out
    assert (tmp_path / "rep" / "displacement.svg").exists()


def test_a_surface_is_recorded_and_used_by_name(
    ident_run: tuple[TrueRig, Path], tmp_path: Path
) -> None:
    _rig, run = ident_run
    lib = tmp_path / "surfaces.toml"
    env = {"ECCBRIDGE_SURFACES": str(lib)}
    code, _out, err = invoke("fit", str(run), "--no-progress", "--surface", "Bench top", env=env)
    assert code == 0, err
    entry = tomllib.loads(lib.read_text())["surfaces"]["bench-top"]
    assert entry["low"] < entry["mu"] < entry["high"] and str(run) in entry["source"]
    code, out, err = invoke("compare", str(run), "--mu", "bench-top", "--json", env=env)
    assert code == 0, err
    assert json.loads(out)["parameters_used"]["mu"] == entry["mu"]
    code, out, err = invoke("compare", str(run), "--mu", "glass", "--json", env=env)
    assert json.loads(out)["parameters_used"]["mu"] == 0.52  # Table 2
    code, _out, err = invoke("compare", str(run), "--mu", "ice", env=env)
    assert code == 2 and "nor a known surface" in err and "bench-top" in err
