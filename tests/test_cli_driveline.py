"""The command line on drivelines: simulate --driveline, --csv/--parquet (units in every
column name), the driveline command and its errors (run in-process through cli.main)."""

import json
import re
import subprocess
import sys

import numpy as np
import pandas as pd
import pytest

import clutchjudder as cj
from clutchjudder.cli import main
from clutchjudder.driveline import PRESETS, load_driveline, preset, save_driveline
from clutchjudder.result import COLUMNS
from clutchjudder.tables import UNITS, table, unit_columns, unit_of

T_END, RATE = "1.5", "200"  # short, coarse runs


def run(name, **kw):
    return cj.simulate(preset(name), t_end=float(T_END), output_rate_hz=float(RATE), **kw)


def as_json(x):
    return json.loads(json.dumps(x))


def one_error_line(capsys, argv, *fragments):
    assert main(argv) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: "), cap.err
    for f in fragments:
        assert f in lines[0]
    return lines[0]


# ---- simulate --driveline ------------------------------------------------------------------
@pytest.mark.parametrize("name", PRESETS)
def test_simulate_each_preset(capsys, tmp_path, name):
    path = tmp_path / "s.json"
    assert main(["simulate", "--driveline", name, "--t-end", T_END, "--output-rate", RATE,
                 "--json", str(path)]) == 0
    out = capsys.readouterr().out
    r = run(name)
    data = json.loads(path.read_text())
    assert data["metrics"] == as_json(r.summary()["metrics"])
    assert name in out and "lock-up time" in out and re.search(r"steps\s+\d+", out)
    assert "time span" in out and f"0 .. {T_END} s" in out
    if len(preset(name).clutches) > 1:
        assert "lock-up per clutch" in out
        for c in preset(name).clutches:
            assert re.search(rf"^\s+{c.name}\s+(n/a|[\d.]+)\s+s$", out, re.MULTILINE)


def test_solver_options_reach_a_driveline_run(tmp_path):
    path = tmp_path / "s.json"
    assert main(["simulate", "--driveline", "dual-mass-flywheel", "--t-end", "1.0",
                 "--output-rate", RATE, "--rtol", "1e-7", "--atol", "1e-9", "--method", "bdf",
                 "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    solver = cj.SolverOptions(t_end=1.0, output_rate_hz=200.0, rtol=1e-7, atol=1e-9,
                              method="bdf")
    r = cj.simulate(preset("dual-mass-flywheel"), solver=solver)
    assert data["solver"]["method"] == "bdf"
    assert data["solver"]["rtol"] == 1e-7 and data["solver"]["atol"] == 1e-9
    assert data["metrics"] == as_json(r.summary()["metrics"])
    assert data["solver"]["steps"] == r.stats.steps


def test_method_reaches_the_paper_run(tmp_path):
    path = tmp_path / "p.json"
    assert main(["simulate", "--lining", "B", "--output-rate", RATE,
                 "--method", "imex", "--json", str(path)]) == 0
    data = json.loads(path.read_text())
    r = cj.simulate(cj.paper_parameters("B").replace(**{"solver.method": "imex"}),
                    output_rate_hz=200.0)
    assert data["solver"] == as_json(r.summary()["solver"])
    assert data["metrics"] == as_json(r.summary()["metrics"])
    assert data["solver"]["exponential_steps"] == 0  # imex: no exponential phases
    auto = cj.simulate(cj.paper_parameters("B"), output_rate_hz=200.0)
    assert auto.stats.exponential_steps > 0


def test_a_driveline_file_and_the_paper_preset(tmp_path, capsys):
    path = save_driveline(preset("front-wheel-drive"), tmp_path / "fwd.toml")
    out_json = tmp_path / "f.json"
    assert main(["simulate", "--driveline", str(path), "--t-end", T_END, "--output-rate", RATE,
                 "--json", str(out_json)]) == 0
    assert json.loads(out_json.read_text())["metrics"] == as_json(
        run("front-wheel-drive").summary()["metrics"])
    capsys.readouterr()
    # the paper's chain runs on its own core and prints the paper's summary
    assert main(["simulate", "--driveline", "paper", "--t-end", T_END, "--output-rate", RATE]) == 0
    out = capsys.readouterr().out
    assert re.search(r"^stiffness reading\s+paper-7hz$", out, re.MULTILINE)


# ---- --csv and --parquet ------------------------------------------------------------------
def read_back(path):
    return pd.read_csv(path) if path.suffix == ".csv" else pd.read_parquet(path)


def check_table(df, result):
    columns = result.columns if hasattr(result, "columns") else COLUMNS
    named = unit_columns(columns)
    assert [c for c in df.columns if c in named] == named  # the result's columns, in order
    for name, unit_name in zip(columns, named, strict=True):
        np.testing.assert_array_equal(df[unit_name].to_numpy(dtype=float),
                                      result.data[:, list(columns).index(name)])
    for body, w in result.speed.items():  # every body, geared ones included
        np.testing.assert_array_equal(df[f"speed_{body}_rad_s"].to_numpy(), w)
        np.testing.assert_array_equal(df[f"angle_{body}_rad"].to_numpy(), result.angle[body])
    suffixes = {u for u, _ in UNITS.values()}
    for c in df.columns:
        assert any(c.endswith("_" + s) for s in suffixes), c
    for c in df.columns:
        if c.endswith(("_code", "_index", "_flag")):
            assert df[c].dtype.kind == "i", c
    assert len(df) == len(result.t)


@pytest.mark.parametrize("name", PRESETS)
def test_csv_and_parquet_of_each_preset(tmp_path, capsys, name):
    csv, parquet = tmp_path / "t.csv", tmp_path / "t.parquet"
    assert main(["simulate", "--driveline", name, "--t-end", T_END, "--output-rate", RATE,
                 "--csv", str(csv), "--parquet", str(parquet)]) == 0
    out = capsys.readouterr().out
    assert f"wrote time series to {csv}" in out and f"wrote time series to {parquet}" in out
    r = run(name)
    for path in (csv, parquet):
        df = read_back(path)
        check_table(df, r)
        pd.testing.assert_frame_equal(df, table(r), check_dtype=False)


def test_csv_and_parquet_of_the_paper_parameters(tmp_path):
    csv, parquet = tmp_path / "b.csv", tmp_path / "b.parquet"
    assert main(["simulate", "--lining", "B", "--t-end", T_END, "--output-rate", RATE,
                 "--csv", str(csv), "--parquet", str(parquet)]) == 0
    r = cj.simulate(cj.paper_parameters("B"), t_end=float(T_END), output_rate_hz=float(RATE))
    for path in (csv, parquet):
        df = read_back(path)
        check_table(df, r)
        for col in ("time_s", "speed_flywheel_rad_s", "torque_input_shaft_Nm", "clamp_load_N",
                    "friction_torque_Nm", "mu_1", "friction_region_code", "capped_flag",
                    "damper_stage_index", "twist_damper_rad", "energy_clutch_J"):
            assert col in df.columns
    import pyarrow.parquet as pq

    meta = json.loads(pq.read_schema(parquet).metadata[b"clutchjudder"])
    assert meta["name"] == r.params.name
    assert meta["units"]["friction_region_code"]["unit"] == "code"
    assert "Karnopp band" in meta["units"]["friction_region_code"]["meaning"]


def test_every_column_of_both_result_types_has_a_unit():
    assert unit_columns(["time", "speed_flywheel", "torque_input_shaft", "clamp_load"]) == [
        "time_s", "speed_flywheel_rad_s", "torque_input_shaft_Nm", "clamp_load_N"]
    expected = {"friction_region": "code", "damper_stage": "index", "capped": "flag",
                "mu": "1", "friction_torque": "Nm", "energy_damping": "J"}
    for c, u in expected.items():
        assert unit_of(c) == u
    all_columns = list(COLUMNS)
    for name in PRESETS[1:]:
        all_columns += run(name).columns
    named = unit_columns(all_columns)
    assert len(named) == len(all_columns)
    for c in ("normal_force_odd_clutch_N", "friction_torque_odd_clutch_Nm", "mu_even_clutch_1",
              "slip_odd_clutch_rad_s", "region_odd_clutch_code", "capped_even_clutch_flag",
              "stage_arc_spring_index", "twist_arc_spring_rad", "energy_hysteresis_J"):
        assert c in named
    with pytest.raises(KeyError, match="no unit"):
        unit_columns(["bogus_column"])


def test_unwritable_time_series_is_one_error_line(tmp_path, capsys):
    one_error_line(capsys, ["simulate", "--driveline", "dual-mass-flywheel", "--t-end", "0.2",
                            "--output-rate", RATE, "--csv", str(tmp_path / "no" / "t.csv")],
                   "cannot write", "t.csv")


# ---- the driveline command ------------------------------------------------------------------
def frequencies_text(d, state):
    return ", ".join(f"{x:.4g}" for x in d.natural_frequencies(state))


@pytest.mark.parametrize("name", PRESETS)
def test_driveline_prints_the_summary_and_natural_frequencies(capsys, name):
    assert main(["driveline", name]) == 0
    out = capsys.readouterr().out
    d = preset(name)
    assert out.strip() == d.summary().strip()
    assert f"every clutch locked: {frequencies_text(d, 'locked')}" in out
    assert f"every clutch free: {frequencies_text(d, 'free')}" in out
    for c in d.clutches if len(d.clutches) > 1 else ():
        assert f"only {c.name} locked: {frequencies_text(d, {c.name: 'locked'})}" in out
    red = d.reduce()
    assert f"reduced bodies ({red.degrees_of_freedom}" in out
    for b in d.bodies:
        assert b.name in out
    for rb in red.bodies:
        assert f"J = {rb.inertia:.6g} kg m^2" in out


def test_driveline_plot_writes_a_png(tmp_path, capsys):
    path = tmp_path / "dcl.png"
    assert main(["driveline", "dual-clutch-launch", "--plot", str(path), "--dpi", "60"]) == 0
    assert f"wrote schematic to {path}" in capsys.readouterr().out
    assert path.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n" and path.stat().st_size > 5_000


def test_driveline_of_a_file_and_save(tmp_path, capsys):
    saved = tmp_path / "dmf.toml"
    assert main(["driveline", "dual-mass-flywheel", "--save", str(saved)]) == 0
    assert load_driveline(saved).to_dict() == preset("dual-mass-flywheel").to_dict()
    capsys.readouterr()
    assert main(["driveline", str(saved)]) == 0
    assert capsys.readouterr().out.strip() == preset("dual-mass-flywheel").summary().strip()


def test_list_presets(capsys):
    assert main(["driveline", "--list-presets"]) == 0
    out = capsys.readouterr().out
    assert [line.split()[0] for line in out.strip().splitlines()] == list(PRESETS)


def test_driveline_runs_as_a_module():
    p = subprocess.run([sys.executable, "-m", "clutchjudder", "driveline", "paper"],
                       capture_output=True, text=True, check=True)
    assert "natural frequencies [Hz], every clutch locked" in p.stdout


# ---- errors: one line, exit 2 --------------------------------------------------------------
@pytest.mark.parametrize("command", ["simulate", "driveline"])
def test_missing_file_and_bad_preset(tmp_path, capsys, command):
    flag = ["--driveline"] if command == "simulate" else []
    one_error_line(capsys, [command, *flag, str(tmp_path / "missing.toml")],
                   "driveline file not found", "missing.toml")
    one_error_line(capsys, [command, *flag, "no-such-preset"], "no-such-preset",
                   "presets: paper, dual-mass-flywheel")
    one_error_line(capsys, [command, *flag, str(tmp_path)], "is a directory")


@pytest.mark.parametrize("text, fragment", [
    ('name = "x"\n[[bodies]\n', "not valid TOML"),
    ('name = "x"\nbodies = 3\n', "bodies"),
    ('name = "x"\n[[bodies]]\nname = "a"\n', "inertia"),
    ("PRESET\n[[bodies]]\nname = \"lonely\"\ninertia = 1.0\n", "lonely"),  # not connected
    ("PRESET\n[[clutches]]\nname = \"c2\"\nfirst = \"disc\"\nsecond = \"disc\"\n",
     "c2"),  # joins a body to itself
])
def test_bad_toml_is_one_error_line(tmp_path, capsys, text, fragment):
    path = tmp_path / "bad.toml"
    good = save_driveline(preset("dual-mass-flywheel"), tmp_path / "good.toml").read_text()
    path.write_text(text.replace("PRESET", good))
    for argv in (["driveline", str(path)], ["simulate", "--driveline", str(path)]):
        line = one_error_line(capsys, argv, str(path))
        assert fragment in line


def test_option_conflicts_and_bad_values(capsys):
    one_error_line(capsys, ["simulate", "--driveline", "paper", "--lining", "B"],
                   "--driveline", "--lining")
    one_error_line(capsys, ["simulate", "--driveline", "paper", "--params", "x.toml"],
                   "--params")
    one_error_line(capsys, ["simulate", "--driveline", "dual-mass-flywheel", "--rtol", "-1"],
                   "solver.rtol")
    one_error_line(capsys, ["simulate", "--driveline", "paper", "--method", "euler"],
                   "--method")
    one_error_line(capsys, ["driveline"], "--list-presets")
    one_error_line(capsys, ["driveline", "paper", "--plot", "x.unknown_format"], "cannot write")


def test_driveline_modes_prints_the_modal_analysis_of_the_named_clutch_states(capsys):
    from clutchjudder.driveline_modes import driveline_modes

    assert main(["driveline", "dual-mass-flywheel", "--modes", "clutch=slipping"]) == 0
    out = capsys.readouterr().out
    expected = driveline_modes(preset("dual-mass-flywheel"), {"clutch": "slipping"})
    for f in expected.flexible_frequencies_hz:
        assert f"{f:.6g}" in out
    assert "clutch slipping" in out


def test_driveline_modes_names_a_bad_clutch_state_in_one_line(capsys):
    assert main(["driveline", "paper", "--modes", "clutch=sliding"]) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and "sliding" in err[0]
    assert main(["driveline", "paper", "--modes", "clutch"]) == 2
    assert "CLUTCH=STATE" in capsys.readouterr().err
