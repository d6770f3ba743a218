"""The command line, run in-process through cli.main (and once as ``python -m``)."""

import json
import math
import re
import subprocess
import sys

import pytest

import clutchjudder as cj
from clutchjudder.cli import main

RATE = "200"  # a coarse output grid keeps each run short


def metric_line(out: str, label: str) -> str:
    m = re.search(rf"^\s*{re.escape(label)}\s+(\S+)", out, re.MULTILINE)
    assert m, f"no '{label}' line in:\n{out}"
    return m.group(1)


def in_process_metrics(lining: str, **kw):
    r = cj.simulate(cj.paper_parameters(lining), output_rate_hz=float(RATE), **kw)
    return {k: (None if isinstance(v, float) and math.isnan(v) else v)
            for k, v in r.metrics.items()}


@pytest.mark.parametrize("lining", ["B", "D"])
def test_simulate_prints_the_lockup_time(capsys, lining):
    assert main(["simulate", "--lining", lining, "--output-rate", RATE]) == 0
    out = capsys.readouterr().out
    expected = cj.simulate(cj.paper_parameters(lining), output_rate_hz=200.0).metrics
    assert float(metric_line(out, "lock-up time")) == pytest.approx(expected["lockup_time_s"],
                                                                    abs=5e-5)
    assert float(metric_line(out, "judder frequency")) == pytest.approx(
        expected["judder_frequency_hz"], abs=5e-4)
    assert f"paper lining {lining} (paper-7hz)" in out
    assert re.search(r"^stiffness reading\s+paper-7hz$", out, re.MULTILINE)
    for label in ("steps", "RHS evaluations", "Jacobian evaluations", "error-test failures",
                  "restarts at events"):
        assert int(metric_line(out, label)) >= 0
    assert re.search(r"wall time\s+[\d.]+ ms", out)
    assert re.search(r"flywheel speed drop at lock-up\s+[\d.]+\s+%", out)


def test_json_matches_the_in_process_run(capsys, tmp_path):
    path = tmp_path / "b.json"
    assert main(["simulate", "--lining", "B", "--output-rate", RATE, "--json", str(path)]) == 0
    assert str(path) in capsys.readouterr().out
    data = json.loads(path.read_text())
    assert data["metrics"] == in_process_metrics("B")
    assert data["lining"] == "B" and data["stiffness_reading"] == "paper-7hz"
    assert data["solver"]["steps"] > 0


def test_json_writes_nan_as_null(tmp_path, capsys):
    path = tmp_path / "short.json"
    assert main(["simulate", "--lining", "C", "--t-end", "4.5", "--output-rate", RATE,
                 "--json", str(path)]) == 0
    text = path.read_text()
    assert "NaN" not in text
    data = json.loads(text)
    assert data["metrics"]["lockup_time_s"] is None and data["metrics"]["locked_up"] is False
    assert data["metrics"] == in_process_metrics("C", t_end=4.5)
    assert re.search(r"lock-up time\s+n/a", capsys.readouterr().out)


def test_reading_and_solver_options_reach_the_run(tmp_path, capsys):
    path = tmp_path / "p.json"
    argv = ["simulate", "--lining", "A", "--reading", "as-printed", "--rtol", "1e-7",
            "--atol", "1e-9", "--t-end", "4.9", "--output-rate", RATE, "--json", str(path)]
    assert main(argv) == 0
    data = json.loads(path.read_text())
    r = cj.simulate(cj.paper_parameters("A", "as-printed"), rtol=1e-7, atol=1e-9, t_end=4.9,
                    output_rate_hz=200.0)
    assert data["metrics"] == json.loads(json.dumps(r.summary()["metrics"]))
    assert data["solver"]["rtol"] == 1e-7 and data["solver"]["atol"] == 1e-9
    assert data["stiffness_reading"] == "as-printed"
    assert "as-printed" in capsys.readouterr().out


def test_params_save_then_simulate_round_trip(tmp_path, capsys):
    toml = tmp_path / "my_clutch.toml"
    assert main(["params", "--lining", "D", "--save", str(toml)]) == 0
    assert toml.exists() and str(toml) in capsys.readouterr().out
    out_file, out_direct = tmp_path / "file.json", tmp_path / "direct.json"
    assert main(["simulate", "--params", str(toml), "--output-rate", RATE,
                 "--json", str(out_file)]) == 0
    assert main(["simulate", "--lining", "D", "--output-rate", RATE,
                 "--json", str(out_direct)]) == 0
    from_file, direct = json.loads(out_file.read_text()), json.loads(out_direct.read_text())
    assert from_file["metrics"] == direct["metrics"] == in_process_metrics("D")
    assert from_file["parameters"] == direct["parameters"]


def test_lining_overrides_the_loaded_parameters(tmp_path, capsys):
    toml = tmp_path / "d.toml"
    cj.save_parameters(cj.paper_parameters("D"), toml)
    out = tmp_path / "b.json"
    assert main(["simulate", "--params", str(toml), "--lining", "B", "--output-rate", RATE,
                 "--json", str(out)]) == 0
    data = json.loads(out.read_text())
    assert data["lining"] == "B" and data["metrics"] == in_process_metrics("B")


def test_params_prints_the_provenance_table(capsys):
    assert main(["params", "--lining", "C", "--reading", "as-printed"]) == 0
    out = capsys.readouterr().out
    params = cj.paper_parameters("C", "as-printed")
    for row in params.describe():
        assert re.search(rf"^{re.escape(row['name'])}\s", out, re.MULTILINE), row["name"]
    hub = re.search(r"^inertias\.hub\s+(\S+)\s+kg m\^2\s+Table 1", out, re.MULTILINE)
    assert hub and float(hub.group(1)) == pytest.approx(params.inertias.hub, rel=1e-5)
    assert re.search(r"^lining\s+C\s+-\s+Table 4$", out, re.MULTILINE)
    assert "as-printed" in out.splitlines()[2]


def test_bad_toml_value_names_the_field(tmp_path, capsys):
    bad = tmp_path / "bad.toml"
    bad.write_text("[inertias]\nhub = -0.001\n")
    assert main(["simulate", "--params", str(bad)]) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ")
    assert "inertias.hub" in lines[0] and "Traceback" not in cap.err
    assert cap.out == ""
    assert main(["params", "--params", str(bad)]) == 2
    assert "inertias.hub" in capsys.readouterr().err


@pytest.mark.parametrize("argv, fragment", [
    (["simulate", "--params", "{tmp}/missing.toml"], "not found"),
    (["simulate", "--params", "{tmp}/syntax.toml"], "not valid TOML"),
    (["simulate", "--params", "{tmp}/unknown.toml"], "clutch.radius"),
    (["simulate", "--rtol", "-1", "--output-rate", RATE], "solver.rtol"),
    (["simulate", "--params", "{tmp}/budget.toml"], "_TOO_MUCH_WORK"),
    (["simulate", "--params", "{tmp}/unknown.toml", "--reading", "as-printed"], "--reading"),
])
def test_errors_are_one_line_with_exit_code_2(tmp_path, capsys, argv, fragment):
    (tmp_path / "syntax.toml").write_text("[clutch\nmean_radius = 0.1\n")
    (tmp_path / "unknown.toml").write_text("[clutch]\nradius = 0.1\n")
    (tmp_path / "budget.toml").write_text("[solver]\nmax_steps = 50\n")  # IntegrationError
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    assert main(argv) == 2
    err = capsys.readouterr().err.strip().splitlines()
    assert len(err) == 1 and err[0].startswith("error: ") and fragment in err[0]


def test_plot_option_writes_a_png(tmp_path, capsys):
    png = tmp_path / "take_up.png"
    assert main(["simulate", "--lining", "A", "--output-rate", RATE, "--plot", str(png)]) == 0
    assert png.stat().st_size > 20_000 and str(png) in capsys.readouterr().out


def test_version_and_usage(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out.strip().startswith(f"clutchjudder {cj.__version__}")
    assert main([]) == 2
    assert "usage" in capsys.readouterr().err
    assert main(["simulate", "--lining", "Z"]) == 2


def test_python_m_clutchjudder():
    proc = subprocess.run(
        [sys.executable, "-m", "clutchjudder", "simulate", "--lining", "C", "--output-rate", "100"],
        capture_output=True, text=True, timeout=120)
    assert proc.returncode == 0, proc.stderr
    assert "lock-up time" in proc.stdout and "paper lining C" in proc.stdout


def test_simulate_warns_beside_an_unreliable_judder_frequency(capsys):
    assert main(["simulate", "--lining", "B", "--reading", "as-printed"]) == 0
    line = re.search(r"^\s*judder frequency\s.*$", capsys.readouterr().out, re.MULTILINE)[0]
    assert "WARNING: unreliable, fewer than 3 periods in the slip window" in line
    assert main(["simulate", "--lining", "B"]) == 0
    out = capsys.readouterr().out
    assert "WARNING" not in re.search(r"^\s*judder frequency\s.*$", out, re.MULTILINE)[0]
    assert re.search(r"judder frequency reliable \(>= 3 periods\)\s+yes", out)
