"""MkDocs hook: the tables that must not go stale are generated from the code at build time.

A page asks for one with a marker on a line of its own:

- ``<!-- parameters -->``: every parameter of ``paper_parameters()`` (name, value, unit,
  source, meaning) from the parameters' own metadata (``ClutchParameters.describe()``);
- ``<!-- parameters-as-printed -->``: the rows that the ``as-printed`` reading changes;
- ``<!-- linings -->``: the coefficients of the paper's linings (``PAPER_LININGS``);
- ``<!-- metrics -->``: every metric in ``clutchjudder.metrics.METRIC_NAMES`` with its unit and
  its definition, taken from the ``clutchjudder.metrics`` documentation;
- ``<!-- cli -->``: every subcommand of ``clutchjudder.cli.build_parser()`` with its options;
- ``<!-- benchmarks -->``: the JSON files in ``benchmarks/results/`` when they exist;
- ``<!-- launch-metrics -->``: each launch's metrics and the run's of a run with repeated
  launches, from ``clutchjudder.launch_metrics.describe_metrics()`` (docs/hot-judder.md);
- ``<!-- shuffle-metrics -->``, ``<!-- order-metrics -->``: the metrics of the shuffle after
  lock-up and of forced against self-excited judder (name, unit, definition, source), from
  ``clutchjudder.shuffle.describe_metrics()`` and ``clutchjudder.order_tracking.describe_metrics()``;
- ``<!-- thermal -->``: every value of a clutch's thermal network (``ClutchThermal``): default,
  unit, source, meaning;
- ``<!-- damping -->``: per preset, the realistic-damping values and the locked modes' damping
  ratios (``damping_section`` here, from ``clutchjudder.driveline._damping``).
- ``<!-- drivelines -->``: every driveline preset (``clutchjudder.driveline.PRESETS``): its
  bodies, elements, degrees of freedom and natural frequencies, and every parameter with its
  value, unit and source (``Driveline.describe()``).

An unknown marker, or a metric without a definition, fails the build.
"""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path
from typing import Any

from mkdocs.exceptions import PluginError

ROOT = Path(__file__).resolve().parent.parent
RESULTS = ROOT / "benchmarks" / "results"
MARKER = re.compile(r"^<!-- ([a-z-]+) -->$", re.M)


# ---- formatting ----------------------------------------------------------------------------
def _cell(text: Any) -> str:
    return str(text).replace("|", "\\|").replace("\n", " ")


def _value(v: Any) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, float):
        return f"{v:.6g}"
    if isinstance(v, tuple | list):
        if v and all(isinstance(p, tuple | list) for p in v):
            return f"{len(v)} points"
        return ", ".join(_value(x) for x in v)
    return str(v)


def _table(header: list[str], rows: list[list[Any]]) -> str:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_cell(c) for c in row) + " |" for row in rows]
    return "\n".join(out)


# ---- parameters ----------------------------------------------------------------------------
def parameters_table() -> str:
    import clutchjudder as cj

    rows = [[f"`{r['name']}`", _value(r["value"]), r["unit"], r["source"], r["doc"]]
            for r in cj.paper_parameters().describe()]
    return _table(["parameter", "value (SI)", "unit", "source", "meaning"], rows)


def drivelines_section() -> str:
    import numpy as np

    from clutchjudder.driveline import PRESETS, preset

    out = []
    for name in PRESETS:
        d = preset(name)
        red = d.reduce()
        freqs = []
        for state in ("locked", "free"):
            try:
                f = d.natural_frequencies(state)
                freqs.append(", ".join(f"{x:.3g}" for x in np.asarray(f) if x > 0))
            except Exception as e:  # noqa: BLE001 - e.g. a tie-up of two locked clutches
                freqs.append(f"({type(e).__name__}: {e})")
        out += [f"### `{name}`", "", _cell(d.description), "",
                f"- bodies: {', '.join(b.name for b in d.bodies)} ({len(red.bodies)} after the "
                f"gear reduction; {red.n_states} states)",
                f"- compliances: {', '.join(c.name for c in d.compliances) or 'none'}",
                f"- clutches: {', '.join(c.name for c in d.clutches) or 'none'}; gears: "
                f"{', '.join(g.name for g in d.gears) or 'none'}; sources: "
                f"{', '.join(s.name for s in d.sources) or 'none'}",
                f"- natural frequencies [Hz], clutches locked: {freqs[0]}",
                f"- natural frequencies [Hz], clutches free: {freqs[1]}", "",
                f"File: `examples/drivelines/{name}.toml`.", "",
                "<details><summary>Every parameter, with its source</summary>", "",
                _table(["parameter", "value (SI)", "unit", "source"],
                       [[f"`{r['name']}`", _value(r["value"]), r.get("unit", ""), r.get("source", "")]
                        for r in d.describe()]),
                "", "</details>", ""]
    return "\n".join(out)


def as_printed_table() -> str:
    import clutchjudder as cj

    a = {r["name"]: r for r in cj.paper_parameters().describe()}
    b = cj.paper_parameters(stiffness_reading="as-printed").describe()
    rows = [[f"`{r['name']}`", _value(a[r["name"]]["value"]), _value(r["value"]), r["unit"],
             r["source"]]
            for r in b if r["name"] in a and a[r["name"]]["value"] != r["value"]]
    if not rows:
        raise PluginError("the as-printed reading changes no parameter: update docs/model.md")
    return _table(["parameter", "paper-7hz", "as-printed", "unit", "source (as-printed)"], rows)


def linings_table() -> str:
    from clutchjudder import PAPER_LININGS, FrictionMaterial

    rows = []
    for name, c in PAPER_LININGS.items():
        lin = FrictionMaterial.paper(name)
        rows.append([f"`{name}`", *[f"{x:g}" for x in c], f"{float(lin.dmu_dv(0.0)):.4f}",
                     lin.source])
    return _table(["lining", "c1 [s^3/m^3]", "c2 [s^2/m^2]", "c3 [s/m]", "c4", "dmu/dv at 0 [s/m]",
                   "source"], rows)


# ---- metrics -------------------------------------------------------------------------------
def _metric_bullets(doc: str) -> list[str]:
    """The top-level bullet items of a docstring, each joined into one line."""
    items: list[str] = []
    current: list[str] | None = None
    for line in doc.splitlines():
        if line.startswith("- "):
            current = [line[2:].strip()]
            items.append(current)  # type: ignore[arg-type]
        elif current is not None and line.startswith("  ") and line.strip():
            current.append(line.strip())
        else:
            current = None
    return [" ".join(parts) for parts in items]  # type: ignore[arg-type]


def _metric_unit(name: str, metrics: Any) -> str:
    # the code's own units if the metrics module publishes them, else the name's suffix
    units = getattr(metrics, "METRIC_UNITS", None)
    if isinstance(units, dict) and name in units:
        return units[name] or "-"
    labels = getattr(metrics, "METRIC_LABELS", None)
    if isinstance(labels, dict) and isinstance(labels.get(name), tuple) and len(labels[name]) > 1:
        return labels[name][1] or "-"
    suffixes = {"_s": "s", "_pct": "%", "_hz": "Hz", "_Nm": "N m", "_rpm": "rpm",
                "_mps2": "m/s^2", "_J": "J"}
    return next((u for s, u in suffixes.items() if name.endswith(s)), "-")


def metrics_table() -> str:
    import clutchjudder.metrics as metrics

    doc = metrics.__doc__ or ""
    bullets = _metric_bullets(doc)
    rows = []
    for name in metrics.METRIC_NAMES:
        tag = f"``{name}``"
        own = [b for b in bullets if b.startswith(tag)]
        where = own or [b for b in bullets if tag in b]
        if not where:
            raise PluginError(f"metric {name!r} is not defined in the clutchjudder.metrics "
                              "docstring: document it there")
        text = where[0]
        if own:
            text = text[len(tag):].lstrip(": ")
        text = text.replace("``", "`")
        rows.append([f"`{name}`", _metric_unit(name, metrics), text])
    helpers = [b.replace("``", "`") for b in bullets
               if not any(b.startswith(f"``{n}``") for n in metrics.METRIC_NAMES)
               and not any(f"``{n}``" in b for n in metrics.METRIC_NAMES)]
    out = _table(["metric", "unit", "definition"], rows)
    if helpers:
        out += "\n\nUsed in these definitions:\n\n" + "\n".join(f"- {h}" for h in helpers)
    return out


# ---- command line --------------------------------------------------------------------------
def _option_rows(parser: argparse.ArgumentParser) -> list[list[str]]:
    fmt = parser._get_formatter()
    rows = []
    for a in parser._actions:
        if isinstance(a, argparse._HelpAction | argparse._SubParsersAction):
            continue
        flags = fmt._format_action_invocation(a) if a.option_strings else (a.metavar or a.dest)
        help_text = fmt._expand_help(a) if a.help else ""
        if a.required and a.option_strings:
            help_text += " (required)"
        rows.append([f"`{flags}`", help_text])
    return rows


def cli_reference() -> str:
    from clutchjudder.cli import build_parser

    parser = build_parser()
    sub = next(a for a in parser._actions if isinstance(a, argparse._SubParsersAction))
    helps = {c.dest: c.help for c in sub._choices_actions}
    out = [parser.description or "", "", f"Options of `{parser.prog}` itself:", "",
           _table(["option", "meaning"], _option_rows(parser)), ""]
    for name, p in sub.choices.items():
        out += [f"### `{parser.prog} {name}`", "", (p.description or helps.get(name) or ""), "",
                "```text", p.format_usage().strip(), "```", "",
                _table(["argument", "meaning"], _option_rows(p)), ""]
    return "\n".join(out)


# ---- benchmarks ----------------------------------------------------------------------------
def _flat(d: Any, prefix: str = "") -> list[tuple[str, Any]]:
    if isinstance(d, dict):
        return [kv for k, v in d.items() for kv in _flat(v, f"{prefix}{k}.")]
    if isinstance(d, list):
        return [(prefix.rstrip("."), f"{len(d)} entries")]
    return [(prefix.rstrip("."), d)]


def _num(x: Any, fmt: str = ".3g") -> str:
    return format(x, fmt) if isinstance(x, int | float) and not isinstance(x, bool) else str(x)


def _render_simulate(data: dict) -> str:
    rows = [[c["lining"], _num(c["native"]["simulate_best_s"] * 1e3),
             _num(c["native"]["core_best_s"] * 1e3), c["native"]["steps"],
             _num(c["scipy_lsoda"]["time_s"] * 1e3), _num(c["ratio_lsoda"])]
            for c in data["cases"]]
    return _table(["lining", "simulate [ms]", "core [ms]", "steps", "SciPy LSODA [ms]",
                   "LSODA / simulate"], rows)


def _render_sweep(data: dict) -> str:
    runs = data["throughput"]["runs"]
    out = _table(["run", "samples/s"], [[k, _num(v["samples_per_s"], ".0f")]
                                        for k, v in runs.items()])
    mem = _table(["samples", "peak RSS [MiB]"], [[m["n"], _num(m["peak_rss_MiB"], ".0f")]
                                                 for m in data["memory"]])
    return out + "\n\n" + mem


def benchmark_results() -> str:
    # issue 15's target table (benchmarks/targets.py) first, then each script's own figures
    files = sorted(RESULTS.glob("*.json"), key=lambda f: (f.stem != "targets", f.name)) \
        if RESULTS.is_dir() else []
    if not files:
        return ("!!! note \"No benchmark results in this build\"\n"
                "    `benchmarks/results/` is empty (it is not kept in the repository). Run the "
                "commands above and build the docs again to see the figures of your machine "
                "here.")
    out = []
    for f in files:
        try:
            data = json.loads(f.read_text())
        except (OSError, ValueError) as e:
            out += [f"### `{f.name}`", "", f"Not readable: {e}", ""]
            continue
        out += [f"### `{f.name}`", "",
                f"From `benchmarks/results/{f.name}` ([the JSON](benchmarks/results/{f.name})).", ""]
        machine = data.get("machine") if isinstance(data, dict) else None
        if isinstance(machine, dict):
            out += ["Machine: " + ", ".join(f"{k} {v}" for k, v in machine.items()
                                            if not isinstance(v, dict | list)), ""]
        md = f.with_suffix(".md")
        try:
            if f.stem == "simulate":
                out.append(_render_simulate(data))
            elif f.stem == "sweep":
                out.append(_render_sweep(data))
            elif md.is_file():
                text = re.sub(r"^(#+)", r"\1##", md.read_text(), flags=re.M)
                out += [f"The summary written with it (`{md.name}`):", "", text]
            else:
                raise KeyError
        except (KeyError, TypeError, IndexError):
            leaves = [(k, v) for k, v in _flat(data) if k != "machine"][:60]
            out.append(_table(["field", "value"], [[f"`{k}`", _num(v)] for k, v in leaves]))
        out.append("")
    return "\n".join(out)


def described_metrics_table(module: str) -> str:
    """The table of a module's ``describe_metrics()`` rows (name, unit, definition, source)."""
    import importlib

    rows = [[f"`{r['name']}`", r["unit"], r["definition"].replace("``", "`"), r["source"]]
            for r in importlib.import_module(module).describe_metrics()]
    if not rows:
        raise PluginError(f"{module}.describe_metrics() gives no metric")
    return _table(["metric", "unit", "definition", "source"], rows)


def thermal_table() -> str:
    """Every value of a clutch's thermal network with its default, unit, source and meaning."""
    from clutchjudder.driveline._thermal import ClutchThermal

    rows = [[f"`{r['name']}`", _cell(r["value"]), r["unit"], _cell(r["source"]), _cell(r["doc"])]
            for r in ClutchThermal().describe()]
    if not rows:
        raise PluginError("ClutchThermal describes no field")
    return _table(["parameter", "default", "unit", "source", "meaning"], rows)


def damping_section() -> str:
    """docs/damping.md's generated block: per preset, each compliance's kind, ratio, own
    mode, viscous coefficient and hysteresis, and the locked modes' damping ratios with and
    without the rule (the ``<!-- damping -->`` marker of docs/hooks.py)."""
    import numpy as np

    from clutchjudder.driveline import PRESETS, preset
    from clutchjudder.driveline._damping import damping_rule, modal_damping_ratios, rule_targets

    def table(header: list[str], rows: list[list[str]]) -> list[str]:
        return _table(header, rows).split("\n")

    out: list[str] = []
    for name in PRESETS:
        d = preset(name)
        dd = preset(name, damping="realistic")
        rule = damping_rule(d)
        out += [f"### `{name}`", ""]
        out += table(["compliance", "kind", "zeta [-]", "its mode [Hz]", "c [N m s/rad]",
                      "hysteresis [N m]", "before: c, hysteresis"],
                     [[f"`{c.name}`", rule.kinds[c.name], f"{rule.ratios[c.name]:g}",
                       f"{rule.own_frequency_hz[c.name]:.4g}", f"{rule.damping[c.name]:.4g}",
                       f"{dd.get(f'compliances.{c.name}.hysteresis'):g}",
                       f"{c.damping:g}, {c.hysteresis:g}"] for c in d.compliances])
        before = modal_damping_ratios(d)
        after = modal_damping_ratios(dd)
        first = rule_targets(dd)
        old = dict(zip(np.round(before.natural_frequencies_hz, 6), before.damping_ratios,
                       strict=True))
        rows = []
        for k, (f, z) in enumerate(zip(after.natural_frequencies_hz, after.damping_ratios,
                                       strict=True)):
            z0 = min(old.items(), key=lambda kv: abs(kv[0] - f))[1] if old else 0.0
            rows.append([f"{f:.4g}", f"{z0:.4f}", f"{z:.4f}",
                         f"{first[k]:.4f}" if k < first.size else "n/a",
                         f"{z * 2 * np.pi * f:.4g}"])
        out += ["", "Locked clutches, the modes' damping ratios from the eigenvalues:", ""]
        out += table(["f_n [Hz]", "zeta as preset", "zeta realistic", "first order",
                      "decay rate zeta omega_n [1/s]"], rows)
        if after.overdamped_roots.size:
            out += ["", "Overdamped roots [1/s]: "
                    + ", ".join(f"{r:.4g}" for r in after.overdamped_roots)]
        out.append("")
    return "\n".join(out)


GENERATORS = {
    "parameters": parameters_table,
    "parameters-as-printed": as_printed_table,
    "linings": linings_table,
    "metrics": metrics_table,
    "shuffle-metrics": lambda: described_metrics_table("clutchjudder.shuffle"),
    "order-metrics": lambda: described_metrics_table("clutchjudder.order_tracking"),
    "cli": cli_reference,
    "benchmarks": benchmark_results,
    "drivelines": drivelines_section,
    "damping": damping_section,
    "thermal": thermal_table,
    "launch-metrics": lambda: described_metrics_table("clutchjudder.launch_metrics"),
}


# ---- hooks ---------------------------------------------------------------------------------
def on_page_markdown(markdown: str, page: Any, config: Any, files: Any) -> str:
    def replace(m: re.Match) -> str:
        name = m.group(1)
        if name not in GENERATORS:
            raise PluginError(f"{page.file.src_path}: unknown marker <!-- {name} -->")
        return GENERATORS[name]()

    return MARKER.sub(replace, markdown)


def on_files(files: Any, config: Any) -> Any:
    """Add the benchmark JSON to the site, beside the page that renders and links it."""
    from mkdocs.structure.files import File

    if RESULTS.is_dir():
        for f in sorted(RESULTS.glob("*.json")):
            files.append(File.generated(config, f"benchmarks/results/{f.name}", abs_src_path=str(f)))
    return files
