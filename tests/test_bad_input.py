"""Every bad input is a ParameterError (or one CLI error line, exit code 2) that names the
field, the value and what is allowed; sizes that come from input are bounded."""

import dataclasses
import itertools
import math
import subprocess
import sys

import pytest

import clutchjudder as cj
from clutchjudder import IntegrationError, ParameterError
from clutchjudder.batch import run_batch
from clutchjudder.cli import main
from clutchjudder.parameters import _GROUPS, MAX_OUTPUT_ROWS, Compliances


def _positive_fields() -> list[str]:
    """Dotted names of every numeric field whose metadata asks for a value > 0."""
    names = []
    base = cj.paper_parameters()
    for key in _GROUPS:
        group = getattr(base, key)
        subs = [(f"compliances.{f.name}", getattr(group, f.name))
                for f in dataclasses.fields(Compliances)] if key == "compliances" else [(key, group)]
        for prefix, obj in subs:
            names += [f"{prefix}.{f.name}" for f in dataclasses.fields(obj)
                      if f.metadata.get("check") == "positive"]
    return names


POSITIVE = _positive_fields()

# Pinned, so that dropping a field's positivity from its metadata fails here too.
EXPECTED_POSITIVE = {
    *(f"inertias.{b}" for b in ("flywheel", "disc", "hub", "gearbox", "differential", "wheels",
                                "vehicle")),
    *(f"compliances.{s}.stiffness" for s in ("input_shaft", "propeller_shaft", "half_shafts",
                                             "tyres")),
    *(f"damper.{k}" for k in ("stiffness_drive_1", "break_angle_drive", "stiffness_drive_2",
                              "stiffness_coast_1", "stiffness_coast_2")),
    *(f"clutch.{k}" for k in ("mean_radius", "friction_faces", "karnopp_band", "max_clamp_load",
                              "cushion_travel")),
    "engine.torque_cap", "engagement.release_time", "engagement.plate_travel",
    *(f"vehicle.{k}" for k in ("mass", "wheel_radius", "gearbox_ratio", "differential_ratio")),
    *(f"solver.{k}" for k in ("t_end", "output_rate_hz", "rtol", "atol", "max_steps",
                              "max_events", "max_order")),
}


def test_the_positive_fields_are_the_expected_ones():
    assert set(POSITIVE) == EXPECTED_POSITIVE
    assert "inertias.vehicle" in POSITIVE


@pytest.mark.parametrize("value", [0, -1])
@pytest.mark.parametrize("name", POSITIVE)
def test_every_positive_field_rejects_zero_and_negative(name, value):
    with pytest.raises(ParameterError) as err:
        cj.paper_parameters().replace(**{name: value})
    e = err.value
    assert e.field == name and e.value == value
    text = str(e)
    assert text.startswith(f"{name} = {value!r}")
    assert "> 0" in text or "integer from 1" in text


def _raises(changes: dict, field: str, *fragments: str) -> ParameterError:
    with pytest.raises(ParameterError) as err:
        cj.paper_parameters().replace(**changes)
    e = err.value
    assert e.field == field, str(e)
    text = str(e)
    assert text.startswith(f"{field} = "), text
    for frag in fragments:
        assert frag in text, (frag, text)
    return e


@pytest.mark.parametrize(("changes", "field", "fragments"), [
    # scalars where a table or a curve is expected
    ({"clutch.cushion_curve": 5}, "clutch.cushion_curve", ("= 5", "(x, y) number pairs")),
    ({"engagement.release_profile": 0.5}, "engagement.release_profile", ("0.5", "pairs")),
    ({"clutch.cushion_curve": [1, 2]}, "clutch.cushion_curve[0]", ("= 1", "(x, y) pair")),
    ({"clutch.cushion_curve": ((0, 0), (1, "1"))}, "clutch.cushion_curve[1]", ("'1'", "numbers")),
    ({"lining.coefficients": 5}, "lining.coefficients", ("= 5", "list of numbers")),
    ({"lining.coefficients": ("0.3",)}, "lining.coefficients[0]", ("'0.3'", "number")),
    ({"lining.table_mu": (0.3, 0.3)}, "lining.table_mu", ("(0.3, 0.3)", "table_speed")),
    ({"compliances.tyres": 5}, "compliances.tyres", ("= 5", "Shaft")),
    ({"inertias": 5}, "inertias", ("= 5", "Inertias")),
    # integers in a documented range
    ({"solver.max_steps": 1e30}, "solver.max_steps", ("1e+30", "integer from 1 to 1000000000")),
    ({"solver.max_steps": 2.7}, "solver.max_steps", ("2.7", "integer")),
    ({"solver.max_events": 1e30}, "solver.max_events", ("1e+30", "integer from 1 to 10000000")),
    ({"solver.max_events": 10.5}, "solver.max_events", ("10.5", "integer")),
    ({"solver.max_order": 2.5}, "solver.max_order", ("2.5", "integer from 1 to 5")),
    ({"solver.max_order": 6}, "solver.max_order", ("6", "integer from 1 to 5")),
    # strings and booleans are not numbers
    ({"inertias.vehicle": "5"}, "inertias.vehicle", ("'5'", "not a string", "> 0")),
    ({"clutch.max_clamp_load": True}, "clutch.max_clamp_load", ("True", "not a boolean")),
    ({"solver.max_steps": True}, "solver.max_steps", ("True", "not a boolean")),
    ({"initial.flywheel_speed": "100"}, "initial.flywheel_speed", ("'100'", "not a string")),
    ({"compliances.tyres.damping": "1"}, "compliances.tyres.damping", ("'1'", ">= 0")),
    # integers too large for a float (TOML allows any)
    ({"inertias.hub": 10**400}, "inertias.hub", ("1000000", "finite")),
    ({"inertias.hub": 10**5000}, "inertias.hub", ("too large to show", "finite")),
    ({"solver.max_steps": -(10**400)}, "solver.max_steps", ("-1000000", "integer")),
    ({"lining.coefficients": (10**400,)}, "lining.coefficients[0]", ("inf", "finite")),
    ({"clutch.cushion_curve": ((0, 0), (1, 10**400))}, "clutch.cushion_curve", ("finite",)),
    # strings where a string is expected
    ({"name": 5}, "name", ("= 5", "string")),
    ({"lining.name": 5}, "lining.name", ("= 5", "string")),
    ({"solver.method": ["auto"]}, "solver.method", ("['auto']", "one of")),
    ({"clutch.friction_model": 5}, "clutch.friction_model", ("= 5", "karnopp")),
    ({"stiffness_reading": 5}, "stiffness_reading", ("= 5", "paper-7hz")),
    ({"solver.stability_limit_detection": 1}, "solver.stability_limit_detection",
     ("= 1", "true or false")),
    # a Shaft's error names the shaft by its full path
    ({"compliances.tyres.stiffness": -5.0}, "compliances.tyres.stiffness", ("-5.0", "> 0")),
    ({"compliances.half_shafts.damping": float("nan")}, "compliances.half_shafts.damping",
     ("nan", "finite")),
    # the output grid is bounded, and the error says how much memory it would take
    ({"solver.t_end": 1e5}, "solver.output_rate_hz", ("1e+08 rows", "26.4 GB", "at most 2e+06")),
    ({"solver.output_rate_hz": 5e7, "solver.t_end": 1.0}, "solver.output_rate_hz",
     ("5e+07 rows", "13.2 GB")),
])
def test_malformed_values_are_parameter_errors(changes, field, fragments):
    _raises(changes, field, *fragments)


def test_integer_fields_take_integral_floats_as_ints():
    s = cj.paper_parameters().replace(**{"solver.max_steps": 5e5, "solver.max_order": 3.0}).solver
    assert s.max_steps == 500_000 and type(s.max_steps) is int
    assert s.max_order == 3 and type(s.max_order) is int
    assert cj.paper_parameters().replace(**{"inertias.hub": 1}).inertias.hub == 1.0  # int for float


def test_the_output_bound_is_inclusive():
    p = cj.paper_parameters().replace(**{"solver.t_end": 2.0, "solver.output_rate_hz":
                                         MAX_OUTPUT_ROWS / 2.0})
    assert p.solver.t_end * p.solver.output_rate_hz == MAX_OUTPUT_ROWS


ORDERED = {"solver.t_end": 1000.0, "solver.output_rate_hz": 100.0, "inertias.hub": 0.003,
           "compliances.tyres.stiffness": 2500.0, "clutch.cushion_travel": 1e-3,
           "engagement.plate_travel": 5e-3}


def test_replace_does_not_depend_on_the_order_of_the_changes():
    # t_end 1000 s is only valid with the rate 100 Hz given in the same call (1000 x 1000
    # Hz would be 1e6 rows: fine; 1e4 s x 1000 Hz would not be)
    changes = {**ORDERED, "solver.t_end": 1e4}
    results = [cj.paper_parameters().replace(**dict(perm))
               for perm in itertools.permutations(changes.items())]
    assert all(r == results[0] for r in results)
    assert results[0].solver.t_end == 1e4 and results[0].solver.output_rate_hz == 100.0
    # cross-group: the cushion travel may exceed the old plate travel if the new one allows it
    p = cj.paper_parameters()
    for perm in itertools.permutations([("clutch.cushion_travel", 5e-3),
                                        ("engagement.plate_travel", 6e-3)]):
        assert p.replace(**dict(perm)).clutch.cushion_travel == 5e-3


def test_replace_gives_the_same_error_whatever_the_order():
    bad = {"inertias.hub": -1.0, "inertias.disc": 0.0, "solver.t_end": 1e6, "clutch.radius": 1.0,
           "damper.damping": -2.0}
    messages = set()
    for perm in itertools.permutations(bad.items()):
        with pytest.raises(ParameterError) as err:
            cj.paper_parameters().replace(**dict(perm))
        messages.add((err.value.field, str(err.value)))
    assert len(messages) == 1, messages


def test_a_whole_group_is_the_base_of_its_dotted_changes():
    p = cj.paper_parameters()
    clutch = dataclasses.replace(p.clutch, max_clamp_load=5000.0)
    for perm in itertools.permutations([("clutch", clutch), ("clutch.mean_radius", 0.11)]):
        c = p.replace(**dict(perm)).clutch
        assert c.max_clamp_load == 5000.0 and c.mean_radius == 0.11


# ---- dicts and TOML files ---------------------------------------------------------------
@pytest.mark.parametrize(("d", "field", "fragment"), [
    ({"clutch": 5}, "clutch", "table"),
    ({"compliances": 5}, "compliances", "table"),
    ({"compliances": {"tyres": 5}}, "compliances.tyres", "table"),
    ({"compliances": {"tyres": {"stiffness": -1.0}}}, "compliances.tyres.stiffness", "> 0"),
    ({"lining": 5}, "lining", "table"),
    ({"lining": {"coefficients": 5}}, "lining.coefficients", "list of numbers"),
    ({"lining": {"table_speed": [0, "a"], "table_mu": [0.3, 0.3]}}, "lining.table_speed[1]",
     "number"),
    ({"name": 5}, "name", "string"),
    ({"solver": {"max_steps": 1e30}}, "solver.max_steps", "integer"),
])
def test_from_dict_rejects_wrongly_shaped_input(d, field, fragment):
    with pytest.raises(ParameterError) as err:
        cj.ClutchParameters.from_dict(d)
    assert err.value.field == field and fragment in str(err.value), str(err.value)
    assert str(err.value).startswith(f"{field} = ")


TOML_CASES = [
    ("name = 5\n", "name", "= 5", "string"),
    ("clutch = 5\n", "clutch", "= 5", "table"),
    ("[clutch]\ncushion_curve = 5\n", "clutch.cushion_curve", "= 5", "pairs"),
    ('[inertias]\nhub = "5"\n', "inertias.hub", "'5'", "not a string"),
    ("[inertias]\nhub = true\n", "inertias.hub", "True", "not a boolean"),
    ("[solver]\nmax_steps = 1e30\n", "solver.max_steps", "1e+30", "integer from 1"),
    ("[solver]\nmax_steps = 2.7\n", "solver.max_steps", "2.7", "integer"),
    ("[compliances.tyres]\nstiffness = -1.0\n", "compliances.tyres.stiffness", "-1.0", "> 0"),
    ("[lining]\nname = 5\ncoefficients = [0.3]\n", "lining.name", "= 5", "string"),
    ("[inertias]\nhub = " + "9" * 400 + "\n", "inertias.hub", "99999", "finite"),
    ("[solver]\nmax_events = 1e400\n", "solver.max_events", "inf", "integer"),
    ("[" + ".".join(["a"] * 1000) + "]\nb = 1\n", "a.a.a.a.a.a.a.a.a", "nested", "at most 8"),
    ("[clutch]\nx = " + "[" * 9 + "]" * 9 + "\n", "clutch.x[0][0][0][0][0][0][0]", "nested",
     "at most 8"),
]


@pytest.mark.parametrize(("text", "field", "value", "allowed"), TOML_CASES)
def test_toml_files_give_parameter_errors(tmp_path, text, field, value, allowed):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    with pytest.raises(ParameterError) as err:
        cj.load_parameters(f)
    assert err.value.field == field
    assert str(err.value).startswith(f"{field} = ") and value in str(err.value)
    assert allowed in str(err.value)


@pytest.mark.parametrize("text", ["x = " + "[" * 1000 + "]" * 1000 + "\n",
                                  "x = " + "{a = " * 1000 + "1" + "}" * 1000 + "\n"])
def test_toml_nested_too_deep_for_the_parser_is_a_parameter_error(tmp_path, text):
    f = tmp_path / "deep.toml"
    f.write_text(text)
    with pytest.raises(ParameterError, match="at most 8 levels") as err:
        cj.load_parameters(f)
    assert err.value.field == "parameter file" and err.value.value == str(f)


def test_toml_files_are_read_at_most_one_mebibyte(tmp_path):
    for path in ("/dev/zero", tmp_path / "big.toml"):
        if path != "/dev/zero":
            path.write_text("# padding\n" * 200_000)  # 2 MB of valid TOML
        with pytest.raises(ParameterError, match=r"at most 1048576 bytes \(1 MiB\)") as err:
            cj.load_parameters(path)
        assert err.value.field == "parameter file" and err.value.value == str(path)
    huge = tmp_path / "huge_int.toml"
    huge.write_text("[inertias]\nhub = " + "9" * 5000 + "\n")  # beyond Python's int parsing
    with pytest.raises(ParameterError, match="4300 digits"):
        cj.load_parameters(huge)
    binary = tmp_path / "binary.toml"
    binary.write_bytes(b"name = \xff\n")
    with pytest.raises(ParameterError, match="UTF-8"):
        cj.load_parameters(binary)


# ---- run_batch, figures, stability ------------------------------------------------------
@pytest.mark.parametrize(("kwargs", "field", "fragment"), [
    ({"trace_rate_hz": 0}, "trace_rate_hz", "> 0"),
    ({"trace_rate_hz": -5.0}, "trace_rate_hz", "> 0"),
    ({"trace_rate_hz": float("nan")}, "trace_rate_hz", "finite"),
    ({"trace_rate_hz": "100"}, "trace_rate_hz", "number"),
    ({"threads": 0}, "threads", "integer from 1 to 256"),
    ({"threads": 1.5}, "threads", "integer"),
    ({"threads": True}, "threads", "integer"),
])
def test_run_batch_options_are_checked(kwargs, field, fragment):
    with pytest.raises(ParameterError) as err:
        run_batch([cj.paper_parameters()], **kwargs)
    assert err.value.field == field and fragment in str(err.value)
    assert str(err.value).startswith(f"{field} = {kwargs[field]!r}")


def test_run_batch_memory_is_bounded_with_the_estimate():
    p = cj.paper_parameters()
    with pytest.raises(ParameterError, match=r"5\.284 GB; at most 4 GB") as err:
        run_batch([p] * 2000, threads=2, trace_rate_hz=1000.0)  # 2000 traces of 5001 rows
    assert err.value.field == "trace_rate_hz"
    big = p.replace(**{"solver.t_end": 400.0, "solver.output_rate_hz": 5000.0})  # 2e6 rows
    with pytest.raises(ParameterError, match="fewer threads") as err:
        run_batch([big] * 8, threads=8)
    assert err.value.field == "threads"


@pytest.mark.parametrize("dpi", [0, 5, 20000, float("nan"), "100"])
def test_figure_resolution_is_bounded(tmp_path, dpi):
    from matplotlib.figure import Figure

    from clutchjudder.plotting import save_figure

    with pytest.raises(ParameterError, match="from 10 to 1000") as err:
        save_figure(Figure(), tmp_path / "f.png", dpi=dpi)
    assert err.value.field == "dpi"


def test_a_figure_without_extension_is_reported_by_the_name_written(tmp_path):
    from matplotlib.figure import Figure

    from clutchjudder.plotting import save_figure

    written = save_figure(Figure(figsize=(1, 1)), tmp_path / "fig", dpi=20)
    assert written == tmp_path / "fig.png" and written.exists()


@pytest.mark.parametrize("v", [1e300, -1.0, float("nan"), 101.0])
def test_stability_slip_speeds_are_bounded(v):
    from clutchjudder.stability import analyse

    with pytest.raises(ParameterError, match="from 0 to 100 m/s") as err:
        analyse(cj.paper_parameters(), slip_speeds=[1.0, v], sensitivities=False)
    assert err.value.field == "slip_speeds[1]"


# ---- integration errors name the integrator in use ----------------------------------------
@pytest.mark.parametrize("method", ["auto", "erk", "imex", "bdf"])
def test_integration_errors_name_the_integrator_in_use(method):
    p = cj.paper_parameters().replace(**{"solver.max_steps": 3, "solver.method": method})
    with pytest.raises(IntegrationError) as err:
        cj.simulate(p, output_rate_hz=50.0)
    text = str(err.value)
    if err.value.flag.startswith("CV_"):
        assert method == "bdf" and text.startswith("CVODE (BDF) failed with CV_")
    else:
        assert err.value.flag.startswith("ARK_") and "CVODE" not in text
        assert text.startswith("the native integrator")
    assert "solver.max_steps" in text or "mxstep" in text


def test_a_native_success_is_not_reported_as_cvode():
    out = run_batch([cj.paper_parameters()], threads=1)
    assert out.ok[0] and out.flag_name[0] != "CV_SUCCESS"


# ---- the command line ---------------------------------------------------------------------
def _one_error_line(capsys, argv, *fragments):
    assert main(argv) == 2
    cap = capsys.readouterr()
    lines = cap.err.strip().splitlines()
    assert len(lines) == 1, cap.err
    assert lines[0].startswith("error: ") and "Traceback" not in cap.err
    for frag in fragments:
        assert frag in lines[0], (frag, lines[0])
    return lines[0]


@pytest.mark.parametrize(("argv", "fragments"), [
    (["simulate", "--t-end", "abc"], ("--t-end", "'abc'", "usage")),
    (["simulate", "--output-rate", "1e9"], ("solver.output_rate_hz", "1e+09", "GB", "at most")),
    (["simulate", "--t-end", "nan"], ("solver.t_end", "nan", "finite")),
    (["simulate", "--rtol", "-1"], ("solver.rtol", "-1.0", "> 0")),
    (["simulate", "--lining", "Z"], ("--lining", "'Z'", "choose from")),
    (["simulate", "--params", "/dev/zero"], ("parameter file", "/dev/zero", "1 MiB")),
    (["reproduce", "--out", "{tmp}/r", "--dpi", "0"], ("--dpi", "0", "10..1000")),
    (["reproduce", "--out", "{tmp}/r", "--dpi", "20000"], ("--dpi", "20000", "10..1000")),
    (["stability", "--dpi", "0"], ("--dpi", "10..1000")),
    (["stability", "--slip-speed", "1e300"], ("--slip-speed", "1e+300", "0 to 100 m/s")),
    (["stability", "--slip-speed", "-1"], ("--slip-speed", "-1", "0 to 100 m/s")),
    ([], ("COMMAND", "usage")),
])
def test_cli_errors_are_one_line_with_exit_code_2(tmp_path, capsys, argv, fragments):
    _one_error_line(capsys, [a.replace("{tmp}", str(tmp_path)) for a in argv], *fragments)


@pytest.mark.parametrize(("text", "field", "value", "allowed"), TOML_CASES)
def test_cli_bad_parameter_files_are_one_line(tmp_path, capsys, text, field, value, allowed):
    f = tmp_path / "bad.toml"
    f.write_text(text)
    line = _one_error_line(capsys, ["simulate", "--params", str(f)], field, value, allowed)
    assert str(f) in line


def test_cli_plot_without_extension_reports_the_png(tmp_path, capsys):
    assert main(["simulate", "--lining", "C", "--output-rate", "100",
                 "--plot", str(tmp_path / "fig")]) == 0
    out = capsys.readouterr().out
    assert (tmp_path / "fig.png").exists() and not (tmp_path / "fig").exists()
    assert f"wrote figure to {tmp_path / 'fig.png'}" in out


@pytest.mark.parametrize("argv", [
    ["simulate", "--params", "/dev/zero"],
    ["simulate", "--params", "{tmp}/deep.toml"],
    ["reproduce", "--out", "{tmp}/r", "--dpi", "0"],
    ["stability", "--slip-speed", "1e300"],
])
def test_cli_errors_in_a_real_process(tmp_path, argv):
    (tmp_path / "deep.toml").write_text("x = " + "[" * 1000 + "]" * 1000 + "\n")
    argv = [a.replace("{tmp}", str(tmp_path)) for a in argv]
    proc = subprocess.run([sys.executable, "-m", "clutchjudder", *argv], capture_output=True,
                          text=True, timeout=120)
    assert proc.returncode == 2
    assert len(proc.stderr.strip().splitlines()) == 1 and proc.stderr.startswith("error: ")
    assert "Traceback" not in proc.stderr and proc.stdout == ""


def test_positive_fields_are_checked_from_the_command_line_too(tmp_path, capsys):
    f = tmp_path / "v.toml"
    f.write_text("[inertias]\nvehicle = 0.0\n")
    _one_error_line(capsys, ["simulate", "--params", str(f)], "inertias.vehicle = 0.0", "> 0")
    assert math.isfinite(cj.paper_parameters().inertias.vehicle)
