"""Command line: ``clutchjudder simulate``, ``clutchjudder params`` and ``--version``.

Examples::

    clutchjudder simulate --lining B
    clutchjudder simulate --params my_clutch.toml --plot take_up.png --json take_up.json
    clutchjudder params --lining C --save my_clutch.toml

Bad parameters, a failed integration or an unreadable file are reported as one
``error: ...`` line on stderr with exit code 2.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
import tomllib
from collections.abc import Sequence
from typing import Any

from .errors import IntegrationError, ParameterError
from .friction import PAPER_LININGS
from .topology import STIFFNESS_READINGS

EXIT_ERROR = 2

# metric key -> (label, unit, format); metrics not listed here are printed by key.
_METRICS: dict[str, tuple[str, str, str]] = {
    "contact_time_s": ("cushion contact", "s", ".4f"),
    "lockup_time_s": ("lock-up time", "s", ".4f"),
    "locked_up": ("locked up", "", ""),
    "reslips": ("re-slips after lock-up", "", "d"),
    "flywheel_drop_pct": ("flywheel speed drop at lock-up", "%", ".2f"),
    "judder_frequency_hz": ("judder frequency", "Hz", ".3f"),
    "judder_torque_pp_Nm": ("dynamic propshaft torque p-p", "N m", ".2f"),
    "gearbox_speed_pp_rpm": ("gearbox speed oscillation p-p", "rpm", ".2f"),
    "vehicle_accel_pp_mps2": ("vehicle fore-aft acceleration p-p", "m/s^2", ".4f"),
    "energy_dissipated_J": ("energy dissipated in the clutch", "J", ".1f"),
    "max_friction_torque_Nm": ("max friction torque", "N m", ".2f"),
    "final_speed_rpm": ("flywheel speed at end", "rpm", ".2f"),
}
_SUFFIX_UNITS = {"_s": "s", "_pct": "%", "_hz": "Hz", "_Nm": "N m", "_rpm": "rpm",
                 "_mps2": "m/s^2", "_J": "J"}


class _CliError(Exception):
    """A user-facing error: printed as ``error: <message>``, exit code 2."""


def _version_string() -> str:
    from . import __version__

    try:
        from . import _core

        return f"clutchjudder {__version__} (SUNDIALS {_core.SUNDIALS_VERSION})"
    except ImportError:  # pragma: no cover - native core missing
        return f"clutchjudder {__version__}"


def build_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="clutchjudder",
        description="Clutch take-up judder simulation (Centea, Rahnejat & Menday 2001).")
    parser.add_argument("--version", action="version", version=_version_string())
    sub = parser.add_subparsers(dest="command", required=True, metavar="COMMAND")

    def add_param_source(p: argparse.ArgumentParser) -> None:
        p.add_argument("--lining", choices=sorted(PAPER_LININGS),
                       help="friction lining of Table 4 (default A); overrides the lining of "
                            "--params")
        p.add_argument("--reading", choices=STIFFNESS_READINGS,
                       help="reading of the Table 3 stiffnesses for the paper parameters "
                            "(default paper-7hz); not with --params")
        p.add_argument("--params", metavar="FILE.toml",
                       help="load the parameter set from a TOML file")

    sim = sub.add_parser("simulate", help="simulate one engagement and print its metrics",
                         description="Simulate one clutch engagement and print its metrics.")
    add_param_source(sim)
    sim.add_argument("--t-end", type=float, metavar="S", help="end time [s]")
    sim.add_argument("--rtol", type=float, metavar="X", help="relative tolerance [-]")
    sim.add_argument("--atol", type=float, metavar="X", help="absolute tolerance [rad, rad/s]")
    sim.add_argument("--output-rate", type=float, metavar="HZ", help="output samples per second")
    sim.add_argument("--plot", metavar="FILE", help="save the engagement figure (png, pdf, svg)")
    sim.add_argument("--json", metavar="FILE", help="write the result summary as JSON")

    par = sub.add_parser("params", help="print the parameters with units and sources",
                         description="Print the provenance table of a parameter set, or save "
                                     "it as TOML.")
    add_param_source(par)
    par.add_argument("--save", metavar="FILE.toml", help="write the parameters as TOML instead")
    return parser


# ---- parameter set ------------------------------------------------------------------------
def _parameters(args: argparse.Namespace):
    from .fileio import load_parameters
    from .parameters import paper_parameters

    if args.params is None:
        return paper_parameters(args.lining or "A", args.reading or "paper-7hz")
    if args.reading is not None:
        raise _CliError("--reading applies to the paper parameters; a --params file sets its "
                        "own stiffnesses")
    try:
        params = load_parameters(args.params)
    except FileNotFoundError:
        raise _CliError(f"parameter file not found: {args.params}") from None
    except IsADirectoryError:
        raise _CliError(f"parameter file is a directory: {args.params}") from None
    except tomllib.TOMLDecodeError as e:
        raise _CliError(f"{args.params}: not valid TOML: {e}") from None
    except ParameterError as e:
        raise _CliError(f"{args.params}: {e}") from None
    except (TypeError, ValueError, AttributeError) as e:  # wrongly shaped tables
        raise _CliError(f"{args.params}: malformed parameter file ({e})") from None
    if args.lining is not None:
        params = params.replace(lining=args.lining)
    return params


# ---- formatting ---------------------------------------------------------------------------
def _table(rows: Sequence[Sequence[str]], align: str, indent: str = "  ") -> list[str]:
    """Rows of cells as aligned text; ``align`` has one of "<" or ">" per column."""
    widths = [max(len(r[i]) for r in rows) for i in range(len(align))]
    return [(indent + "  ".join(f"{c:{a}{w}}" for c, a, w in zip(r, align, widths, strict=True)))
            .rstrip() for r in rows]


def _metric_rows(metrics: dict[str, Any]) -> list[tuple[str, str, str]]:
    rows = []
    for key, value in metrics.items():
        label, unit, spec = _METRICS.get(key, (key, "", ""))
        if key not in _METRICS:
            unit = next((u for s, u in _SUFFIX_UNITS.items() if key.endswith(s)), "")
        if isinstance(value, bool):
            text = "yes" if value else "no"
        elif value is None or (isinstance(value, float) and math.isnan(value)):
            text = "n/a"
        elif isinstance(value, int):
            text = f"{value:d}"
        elif isinstance(value, float):
            text = f"{value:{spec or '.6g'}}"
        else:
            text = str(value)
        rows.append((label, text, unit))
    return rows


def _format_value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.0f}" if v.is_integer() and abs(v) < 1e12 else f"{v:.6g}"
    if isinstance(v, (tuple, list)):
        if v and all(isinstance(p, (tuple, list)) and len(p) == 2 for p in v):
            def pt(p):
                return f"({p[0]:.3g}, {p[1]:.3g})"

            return f"{len(v)} points {pt(v[0])}..{pt(v[-1])}" if len(v) > 3 else \
                ", ".join(pt(p) for p in v)
        return "[" + ", ".join(_format_value(x) for x in v) + "]"
    return str(v)


def _print_summary(result, wall_s: float, out) -> None:
    p = result.params
    s = result.stats
    print(f"{_version_string()}: simulate", file=out)
    print(file=out)
    head = [("parameter set", p.name),
            ("lining", f"{p.lining.name} ({p.lining.source})"),
            ("stiffness reading", p.stiffness_reading),
            ("time span", f"0 .. {p.solver.t_end:g} s, output at {p.solver.output_rate_hz:g} Hz")]
    for line in _table(head, "<<", indent=""):
        print(line, file=out)
    print(file=out)
    print("metrics", file=out)
    for line in _table(_metric_rows(result.metrics), "<><"):
        print(line, file=out)
    print(file=out)
    print(f"solver (CVODE BDF, rtol {p.solver.rtol:g}, atol {p.solver.atol:g})", file=out)
    solver = [("steps", f"{s.steps:d}"),
              ("RHS evaluations", f"{s.rhs_evals:d}"),
              ("Jacobian evaluations", f"{s.jacobian_evals:d}"),
              ("error-test failures", f"{s.error_test_failures:d}"),
              ("nonlinear convergence failures", f"{s.nonlinear_convergence_failures:d}"),
              ("restarts at events", f"{s.restarts:d}"),
              ("wall time", f"{wall_s * 1e3:.1f} ms")]
    for line in _table(solver, "<>"):
        print(line, file=out)


def _json_ready(x: Any) -> Any:
    """NaN and infinities as null, tuples as lists, numpy scalars as Python numbers."""
    if isinstance(x, dict):
        return {str(k): _json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_ready(v) for v in x]
    if hasattr(x, "item") and not isinstance(x, (str, bytes)):  # numpy scalar
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


# ---- commands -----------------------------------------------------------------------------
def _cmd_simulate(args: argparse.Namespace) -> int:
    from .simulate import simulate

    params = _parameters(args)
    t0 = time.perf_counter()
    result = simulate(params, t_end=args.t_end, output_rate_hz=args.output_rate,
                      rtol=args.rtol, atol=args.atol)
    wall = time.perf_counter() - t0
    _print_summary(result, wall, sys.stdout)
    if args.json:
        try:
            with open(args.json, "w") as fh:
                json.dump(_json_ready(result.summary()), fh, indent=2, allow_nan=False)
                fh.write("\n")
        except OSError as e:
            raise _CliError(f"cannot write {args.json}: {e.strerror or e}") from None
        print(f"\nwrote summary to {args.json}")
    if args.plot:
        from .plotting import plot_engagement, save_figure

        try:
            save_figure(plot_engagement(result), args.plot)
        except OSError as e:
            raise _CliError(f"cannot write {args.plot}: {e.strerror or e}") from None
        except ValueError as e:  # e.g. an unknown image format
            raise _CliError(f"cannot write {args.plot}: {e}") from None
        print(f"{'' if args.json else chr(10)}wrote figure to {args.plot}")
    return 0


def _cmd_params(args: argparse.Namespace) -> int:
    params = _parameters(args)
    if args.save:
        from .fileio import save_parameters

        try:
            path = save_parameters(params, args.save)
        except OSError as e:
            raise _CliError(f"cannot write {args.save}: {e.strerror or e}") from None
        print(f"wrote {params.name!r} to {path}")
        return 0
    print(f"parameter set      {params.name}")
    print(f"lining             {params.lining.name} ({params.lining.source})")
    print(f"stiffness reading  {params.stiffness_reading}")
    print()
    rows = [("name", "value", "unit", "source")]
    rows += [(r["name"], _format_value(r["value"]), r["unit"], r["source"])
             for r in params.describe()]
    lines = _table(rows, "<><<", indent="")
    print(lines[0])
    print("-" * max(len(line) for line in lines))
    for line in lines[1:]:
        print(line)
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    """Run the command line; returns the exit code (0 ok, 2 usage or model error)."""
    parser = build_parser()
    try:
        args = parser.parse_args(argv)
    except SystemExit as e:  # --help, --version and usage errors
        return e.code if isinstance(e.code, int) else (0 if e.code is None else EXIT_ERROR)
    try:
        if args.command == "simulate":
            return _cmd_simulate(args)
        return _cmd_params(args)
    except (_CliError, ParameterError, IntegrationError) as e:
        print(f"error: {e}", file=sys.stderr)
        return EXIT_ERROR
    except BrokenPipeError:  # output piped into `head` and the like: stop quietly
        import os

        os.dup2(os.open(os.devnull, os.O_WRONLY), sys.stdout.fileno())
        return 0


if __name__ == "__main__":  # pragma: no cover
    sys.exit(main())
