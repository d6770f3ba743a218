"""Analysis of a finished sweep: how often it judders, and which input matters most.

- :func:`probability`: the share of samples with a metric above (or below) a threshold,
  with a Wilson or Clopper-Pearson confidence interval.
- :func:`rank_correlations`: Spearman rank correlation and partial rank correlation (PRCC)
  of a metric with every swept input, ranked.
- :func:`sobol_indices`: first-order and total Sobol indices (SALib) of a Saltelli design.
- :func:`plot_histogram`, :func:`plot_scatter`, :func:`plot_sensitivity`: matplotlib figures.
- :func:`write_report`: all of it as figures, ``report.md`` and ``summary.json`` in a folder
  (``clutchjudder sweep-report DIR``).

Every function takes a :class:`~clutchjudder.sweep.SweepResult`, the output folder of a sweep
or (except the Sobol indices) a DataFrame of its rows.
"""

from __future__ import annotations

import json
import math
from collections import Counter
from dataclasses import asdict, dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np
from matplotlib.figure import Figure
from scipy import stats

from ._common import METRIC_LABELS as _METRICS
from ._common import SUFFIX_UNITS as _SUFFIX_UNITS
from .sweep import SweepResult

if TYPE_CHECKING:
    import pandas as pd

__all__ = [
    "Probability", "clopper_pearson_interval", "plot_histogram", "plot_scatter",
    "plot_sensitivity", "probability", "rank_correlations", "sobol_indices", "wilson_interval",
    "write_report",
]

DEFAULT_METRIC = "judder_torque_pp_Nm"
_META_COLUMNS = ("status", "flag", "message", "steps")


# ---- inputs ---------------------------------------------------------------------------------
def _as_result(obj: Any) -> SweepResult | None:
    if isinstance(obj, SweepResult):
        return obj
    if isinstance(obj, (str, Path)):
        return SweepResult.load(obj)
    return None


def _frame(obj: Any, columns: list[str] | None = None) -> pd.DataFrame:
    res = _as_result(obj)
    if res is not None:
        return res.to_pandas(columns)
    df = obj if columns is None else obj[[c for c in columns if c in obj.columns]]
    if "status" not in df.columns:  # a bare table of simulated rows
        df = df.assign(status="ok")
    return df


def _input_names(obj: Any, df: pd.DataFrame) -> list[str]:
    res = _as_result(obj)
    if res is not None:
        return list(res.names)
    metric_like = set(_META_COLUMNS)
    return [c for c in df.columns if c not in metric_like and ("." in c or c == "lining")]


def _category_order(obj: Any, name: str, values: Any) -> list[Any]:
    res = _as_result(obj)
    if res is not None and name in res.spec.parameters:
        d = res.spec.parameters[name]
        if hasattr(d, "values"):
            return list(d.values)
    return sorted(set(values))


def _numeric_input(obj: Any, name: str, col: pd.Series) -> np.ndarray:
    """An input column as numbers: categories (lining names) as their codes in spec order."""
    if col.dtype.kind in "fiub":
        return col.to_numpy(dtype=float)
    order = {v: i for i, v in enumerate(_category_order(obj, name, col))}
    return np.array([order.get(v, np.nan) for v in col], dtype=float)


# ---- probability ----------------------------------------------------------------------------
def wilson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Wilson score interval of a binomial proportion k/n."""
    if n <= 0:
        return (math.nan, math.nan)
    z = float(stats.norm.ppf(0.5 + confidence / 2))
    p = k / n
    denom = 1 + z * z / n
    centre = (p + z * z / (2 * n)) / denom
    half = z * math.sqrt(p * (1 - p) / n + z * z / (4 * n * n)) / denom
    return (max(0.0, centre - half), min(1.0, centre + half))


def clopper_pearson_interval(k: int, n: int, confidence: float = 0.95) -> tuple[float, float]:
    """Exact (Clopper-Pearson) interval of a binomial proportion k/n."""
    if n <= 0:
        return (math.nan, math.nan)
    a = 1 - confidence
    low = 0.0 if k == 0 else float(stats.beta.ppf(a / 2, k, n - k + 1))
    high = 1.0 if k == n else float(stats.beta.ppf(1 - a / 2, k + 1, n - k))
    return (low, high)


@dataclass(frozen=True)
class Probability:
    """P(metric > threshold) (or < with ``above=False``) estimated from the sweep."""

    metric: str
    threshold: float
    above: bool
    k: int            # samples beyond the threshold
    n: int            # samples counted
    estimate: float   # k / n
    low: float
    high: float
    confidence: float
    method: str
    n_failed: int     # samples that did not simulate (excluded, or counted as judder)
    n_nan: int        # simulated samples whose metric is NaN (excluded)
    failed: str       # "exclude" or "count"

    def __str__(self) -> str:
        op = ">" if self.above else "<"
        extra = []
        if self.n_failed:
            extra.append(f"{self.n_failed} failed samples "
                         + ("excluded" if self.failed == "exclude" else "counted as beyond"))
        if self.n_nan:
            extra.append(f"{self.n_nan} with no value excluded")
        tail = f"; {', '.join(extra)}" if extra else ""
        return (f"P({self.metric} {op} {self.threshold:g}) = {self.estimate:.4g} "
                f"[{self.low:.4g}, {self.high:.4g}] ({self.confidence:.0%} {self.method}; "
                f"{self.k} of {self.n} samples{tail})")


def probability(result: Any, metric: str, threshold: float, *, above: bool = True,
                confidence: float = 0.95, method: str = "wilson",
                failed: str = "exclude") -> Probability:
    """The share of samples with ``metric`` above ``threshold`` (below with ``above=False``)
    and its confidence interval (``method`` "wilson" or "clopper-pearson").

    Samples that did not simulate are excluded (``failed="exclude"``) or counted as beyond
    the threshold (``failed="count"``, the conservative reading); simulated samples whose
    metric is NaN (for example no lock-up time) are excluded. Both counts are reported.
    """
    if method not in ("wilson", "clopper-pearson"):
        raise ValueError(f"method must be 'wilson' or 'clopper-pearson', not {method!r}")
    if failed not in ("exclude", "count"):
        raise ValueError(f"failed must be 'exclude' or 'count', not {failed!r}")
    if not 0 < confidence < 1:
        raise ValueError(f"confidence must be in (0, 1), not {confidence!r}")
    if isinstance(threshold, bool) or not isinstance(threshold, (int, float, np.integer, np.floating)) \
            or not math.isfinite(threshold):
        raise ValueError(f"threshold must be a finite number, not {threshold!r}")
    df = _frame(result, ["status", metric])
    if metric not in df.columns:
        raise KeyError(f"no metric {metric!r} in the sweep")
    ok = (df["status"] == "ok").to_numpy()
    x = df[metric].to_numpy(dtype=float)
    finite = ok & np.isfinite(x)
    n_failed = int((~ok).sum())
    n_nan = int((ok & ~np.isfinite(x)).sum())
    beyond = (x > threshold) if above else (x < threshold)
    k = int((beyond & finite).sum())
    n = int(finite.sum())
    if failed == "count":
        k += n_failed
        n += n_failed
    lo, hi = (wilson_interval if method == "wilson" else clopper_pearson_interval)(k, n, confidence)
    return Probability(metric, float(threshold), above, k, n, k / n if n else math.nan, lo, hi,
                       confidence, method, n_failed, n_nan, failed)


# ---- sensitivity ----------------------------------------------------------------------------
def _prcc(ranks_x: np.ndarray, rank_y: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    n, p = ranks_x.shape
    r = np.full(p, np.nan)
    pv = np.full(p, np.nan)
    for j in range(p):
        others = np.delete(ranks_x, j, axis=1)
        a = np.column_stack([np.ones(n), others])
        res_x = ranks_x[:, j] - a @ np.linalg.lstsq(a, ranks_x[:, j], rcond=None)[0]
        res_y = rank_y - a @ np.linalg.lstsq(a, rank_y, rcond=None)[0]
        sx, sy = np.linalg.norm(res_x), np.linalg.norm(res_y)
        if sx < 1e-9 * n or sy < 1e-9 * n:
            continue
        r[j] = float(np.clip(res_x @ res_y / (sx * sy), -1.0, 1.0))
        dof = n - 2 - (p - 1)
        if dof > 0:
            t = r[j] * math.sqrt(dof / max(1e-300, 1 - r[j] ** 2))
            pv[j] = float(2 * stats.t.sf(abs(t), dof))
    return r, pv


def rank_correlations(result: Any, metric: str, inputs: list[str] | None = None) -> pd.DataFrame:
    """Spearman and partial rank correlation (PRCC) of ``metric`` with each input.

    Uses the simulated samples with a finite metric. Categorical inputs (lining names) are
    coded by their order in the spec. Inputs that do not vary get NaN. Rows are sorted by
    |PRCC| (then |Spearman|), largest first; columns: spearman, spearman_p, prcc, prcc_p, n.
    """
    import pandas as pd

    df = _frame(result)
    names = list(inputs) if inputs is not None else _input_names(result, df)
    if metric not in df.columns:
        raise KeyError(f"no metric {metric!r} in the sweep")
    y = df[metric].to_numpy(dtype=float)
    keep = (df["status"] == "ok").to_numpy() & np.isfinite(y)
    x = np.column_stack([_numeric_input(result, nm, df[nm]) for nm in names]) if names else \
        np.empty((len(df), 0))
    keep &= np.isfinite(x).all(axis=1)
    x, y = x[keep], y[keep]
    n = len(y)
    varying = [j for j in range(x.shape[1]) if n > 2 and np.ptp(x[:, j]) > 0]
    rho = np.full(len(names), np.nan)
    rho_p = np.full(len(names), np.nan)
    prcc = np.full(len(names), np.nan)
    prcc_p = np.full(len(names), np.nan)
    if varying and np.ptp(y) > 0:
        for j in varying:
            s = stats.spearmanr(x[:, j], y)
            rho[j], rho_p[j] = float(s.statistic), float(s.pvalue)
        rx = np.column_stack([stats.rankdata(x[:, j]) for j in varying])
        r, pv = _prcc(rx, stats.rankdata(y))
        prcc[varying], prcc_p[varying] = r, pv
    out = pd.DataFrame({"spearman": rho, "spearman_p": rho_p, "prcc": prcc, "prcc_p": prcc_p,
                        "n": n}, index=pd.Index(names, name="input"))
    order = np.lexsort((-np.nan_to_num(np.abs(rho), nan=-1.0), -np.nan_to_num(np.abs(prcc), nan=-1.0)))
    return out.iloc[order]


def sobol_indices(result: Any, metric: str, *, confidence: float = 0.95, seed: int = 0) -> pd.DataFrame:
    """First-order (S1) and total (ST) Sobol indices of ``metric`` with their confidence
    half-widths, by SALib, for a sweep with ``design = "saltelli"``.

    Needs the complete sweep with a finite metric in every row (SALib's estimators use the
    rows' positions in the Saltelli sequence); raises ``ValueError`` naming the problem.
    """
    import pandas as pd

    res = _as_result(result)
    if res is None:
        raise TypeError("Sobol indices need the SweepResult (or its folder), not a bare table")
    spec = res.spec
    if spec.design != "saltelli":
        raise ValueError(f"Sobol indices need a Saltelli design (design = \"saltelli\"); this "
                         f"sweep's design is {spec.design!r}")
    if not res.complete:
        raise ValueError(f"the sweep is not complete ({res.n_done} of {spec.n_samples} rows)")
    y = res.metric(metric)
    bad = int((~np.isfinite(y)).sum())
    if bad:
        raise ValueError(f"{bad} of {len(y)} rows have no finite {metric} (failed samples or "
                         "NaN metrics); SALib's Sobol estimators need every row")
    from SALib.analyze import sobol as salib_sobol

    problem = {"num_vars": len(spec.names), "names": list(spec.names),
               "bounds": [[0.0, 1.0]] * len(spec.names)}
    si = salib_sobol.analyze(problem, y, calc_second_order=spec.second_order,
                             conf_level=confidence, seed=seed)
    return pd.DataFrame({"S1": si["S1"], "S1_conf": si["S1_conf"], "ST": si["ST"],
                         "ST_conf": si["ST_conf"]},
                        index=pd.Index(list(spec.names), name="input")).sort_values("ST", ascending=False)


# ---- figures --------------------------------------------------------------------------------
def _label(name: str) -> str:
    if name in _METRICS:
        label, unit, _ = _METRICS[name]
        return f"{label} [{unit}]" if unit else label
    unit = next((u for s, u in _SUFFIX_UNITS.items() if name.endswith(s)), "")
    return f"{name} [{unit}]" if unit else name


def plot_histogram(result: Any, metric: str, *, threshold: float | None = None, bins: int = 60,
                   fig: Figure | None = None) -> Figure:
    """Histogram of ``metric`` over the simulated samples, with the threshold marked."""
    df = _frame(result, ["status", metric])
    x = df[metric].to_numpy(dtype=float)
    x = x[(df["status"] == "ok").to_numpy() & np.isfinite(x)]
    fig = fig or Figure(figsize=(7.0, 4.2), layout="constrained")
    ax = fig.add_subplot()
    if x.size:
        ax.hist(x, bins=bins, color="tab:blue", alpha=0.8)
    if threshold is not None:
        ax.axvline(threshold, color="tab:red", lw=1.5, ls="--", label=f"threshold {threshold:g}")
        ax.legend()
    ax.set_xlabel(_label(metric))
    ax.set_ylabel("samples")
    ax.set_title(f"{metric}: {x.size} samples")
    return fig


def plot_scatter(result: Any, metric: str, inputs: list[str] | None = None, *,
                 threshold: float | None = None, max_points: int = 20000,
                 fig: Figure | None = None) -> Figure:
    """``metric`` against each input (one panel each; at most ``max_points`` points, a fixed
    random subset when there are more), with the threshold marked."""
    df = _frame(result)
    names = list(inputs) if inputs is not None else _input_names(result, df)
    ok = (df["status"] == "ok").to_numpy() & np.isfinite(df[metric].to_numpy(dtype=float))
    d = df[ok]
    if len(d) > max_points:
        d = d.iloc[np.sort(np.random.default_rng(0).choice(len(d), max_points, replace=False))]
    ncol = min(3, max(1, len(names)))
    nrow = max(1, math.ceil(len(names) / ncol))
    fig = fig or Figure(figsize=(4.2 * ncol, 3.4 * nrow), layout="constrained")
    y = d[metric].to_numpy(dtype=float)
    for k, nm in enumerate(names):
        ax = fig.add_subplot(nrow, ncol, k + 1)
        col = d[nm]
        if col.dtype.kind in "fiub":
            ax.scatter(col.to_numpy(dtype=float), y, s=4, alpha=0.4, lw=0)
        else:
            cats = _category_order(result, nm, col)
            codes = _numeric_input(result, nm, col)
            jitter = np.random.default_rng(1).uniform(-0.2, 0.2, len(codes))
            ax.scatter(codes + jitter, y, s=4, alpha=0.4, lw=0)
            ax.set_xticks(range(len(cats)), [str(c) for c in cats])
        if threshold is not None:
            ax.axhline(threshold, color="tab:red", lw=1.0, ls="--")
        ax.set_xlabel(nm)
        if k % ncol == 0:
            ax.set_ylabel(_label(metric))
    return fig


def plot_sensitivity(ranking: pd.DataFrame, *, title: str = "", fig: Figure | None = None) -> Figure:
    """Bars of Spearman and PRCC per input (a :func:`rank_correlations` table)."""
    fig = fig or Figure(figsize=(7.0, 0.5 + 0.45 * max(2, len(ranking))), layout="constrained")
    ax = fig.add_subplot()
    pos = np.arange(len(ranking))[::-1]
    ax.barh(pos + 0.2, np.nan_to_num(ranking["prcc"].to_numpy(dtype=float)), 0.4, label="PRCC")
    ax.barh(pos - 0.2, np.nan_to_num(ranking["spearman"].to_numpy(dtype=float)), 0.4,
            label="Spearman", alpha=0.7)
    ax.set_yticks(pos, list(ranking.index))
    ax.axvline(0, color="k", lw=0.8)
    ax.set_xlim(-1, 1)
    ax.set_xlabel("rank correlation")
    ax.legend(loc="lower right")
    if title:
        ax.set_title(title)
    return fig


def _save(fig: Figure, path: Path) -> None:
    from .plotting import save_figure

    save_figure(fig, path, dpi=110)


# ---- report ---------------------------------------------------------------------------------
def _fmt(x: Any) -> str:
    if x is None or (isinstance(x, float) and not math.isfinite(x)):
        return "n/a"
    if isinstance(x, float):
        return f"{x:.4g}"
    return str(x)


def _md_table(header: list[str], rows: list[list[Any]]) -> list[str]:
    out = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    out += ["| " + " | ".join(_fmt(c) for c in r) + " |" for r in rows]
    return out


def _json_ready(x: Any) -> Any:
    if isinstance(x, dict):
        return {str(k): _json_ready(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_json_ready(v) for v in x]
    if isinstance(x, np.generic):
        x = x.item()
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


def write_report(result: Any, out: str | Path | None = None, *, metric: str | None = None,
                 threshold: float | None = None, above: bool | None = None,
                 confidence: float | None = None, method: str | None = None) -> Path:
    """Figures, ``report.md`` and ``summary.json`` for a sweep; returns the Markdown path.

    ``result``: a :class:`SweepResult` or a sweep's output folder. ``out``: the report
    folder (default ``<sweep folder>/report``). ``metric``, ``threshold``, ``above``,
    ``confidence`` and ``method`` default to the spec's ``[report]`` table, then to
    ``judder_torque_pp_Nm``, no threshold, above, 0.95 and Wilson.
    """
    res = _as_result(result)
    if res is None:
        raise TypeError("write_report needs a SweepResult or a sweep folder")
    spec = res.spec
    if out is None:
        if res.path is None:
            raise ValueError("the sweep has no output folder; give out=...")
        out = res.path / "report"
    out = Path(out)
    (out / "figures").mkdir(parents=True, exist_ok=True)
    rep = dict(spec.report)
    metric = metric or rep.get("metric", DEFAULT_METRIC)
    threshold = threshold if threshold is not None else rep.get("threshold")
    above = above if above is not None else rep.get("above", True)
    confidence = confidence if confidence is not None else rep.get("confidence", 0.95)
    method = method or rep.get("method", "wilson")

    df = res.to_pandas()
    if metric not in df.columns:
        raise KeyError(f"no metric {metric!r} in the sweep; metrics: {list(res.metric_names)}")
    counts = {s: int((df["status"] == s).sum()) for s in ("ok", "failed", "invalid", "error")}
    summary: dict[str, Any] = {"name": spec.name, "design": spec.design, "seed": spec.seed,
                               "n_samples": spec.n_samples, "n_done": len(df), "status": counts,
                               "metric": metric}
    b = spec.base
    lines = [f"# Sweep report: {spec.name}", ""]
    if len(df) < spec.n_samples:
        lines += [f"**Incomplete:** {len(df)} of {spec.n_samples} samples are done "
                  "(`clutchjudder sweep ... --resume` continues it).", ""]
    lines += [f"- design: {spec.design}, {spec.n_samples} samples, seed {spec.seed}",
              f"- base: {b.name}; lining {b.lining.name}; stiffness reading "
              f"{b.stiffness_reading}; 0 .. {b.solver.t_end:g} s at "
              f"{b.solver.output_rate_hz:g} Hz, rtol {b.solver.rtol:g}", ""]
    lines += ["## Inputs", ""]
    lines += _md_table(["parameter", "base value", "distribution"],
                       [[nm, _fmt(_base_value(b, nm)), f"`{d.describe()}`"]
                        for nm, d in spec.parameters.items()])
    for g in spec.correlated:
        lines += ["", f"Correlated (Gaussian copula): {', '.join(g.names)}; correlation "
                  f"{[list(r) for r in g.correlation]}"]
    lines += ["", "## Samples", ""]
    lines += _md_table(["status", "samples", "share"],
                       [[s, c, f"{c / max(1, len(df)):.2%}"] for s, c in counts.items()])
    bad = df[df["status"] != "ok"]
    if len(bad):
        reasons = Counter(zip(bad["status"], bad["flag"], strict=True))
        example = {key: bad[(bad["status"] == key[0]) & (bad["flag"] == key[1])]["message"].iloc[0]
                   for key in reasons}
        lines += ["", "Why samples failed (most common first; each row keeps its message):", ""]
        lines += _md_table(["status", "flag", "samples", "example message"],
                           [[s, f, c, example[(s, f)][:160].replace("|", "/")]
                            for (s, f), c in reasons.most_common(10)])
        summary["failures"] = [{"status": s, "flag": f, "samples": c} for (s, f), c in
                               reasons.most_common()]

    lines += ["", "## Judder probability", ""]
    if threshold is not None:
        pr = probability(res, metric, threshold, above=above, confidence=confidence, method=method)
        pr_cons = probability(res, metric, threshold, above=above, confidence=confidence,
                              method=method, failed="count")
        lines += [f"**{pr}**", ""]
        if pr.n_failed:
            lines += [f"Counting the failed samples as judder: {pr_cons.estimate:.4g} "
                      f"[{pr_cons.low:.4g}, {pr_cons.high:.4g}].", ""]
        summary["probability"] = asdict(pr)
    else:
        lines += ["No threshold given: set `threshold` in the spec's `[report]` table or pass "
                  "`--threshold`.", ""]

    lines += ["## Metrics", ""]
    rows = []
    stats_out = {}
    ok = df["status"] == "ok"
    for m in res.metric_names:
        x = df.loc[ok, m].to_numpy(dtype=float)
        x = x[np.isfinite(x)]
        if x.size:
            q = np.percentile(x, [5, 50, 95])
            row = [m, x.size, x.mean(), x.std(ddof=1) if x.size > 1 else math.nan, x.min(),
                   q[0], q[1], q[2], x.max()]
        else:
            row = [m, 0] + [math.nan] * 7
        rows.append(row)
        stats_out[m] = dict(zip(["n", "mean", "std", "min", "p5", "p50", "p95", "max"], row[1:],
                                strict=True))
    lines += _md_table(["metric", "n", "mean", "std", "min", "p5", "median", "p95", "max"], rows)
    summary["metrics"] = stats_out

    lines += ["", f"## Sensitivity of {metric}", ""]
    ranking = rank_correlations(res, metric)
    lines += ["Spearman rank correlation and partial rank correlation (PRCC: the rank "
              "correlation left once the other inputs' ranks are regressed out), largest |PRCC| "
              "first" + (" (categorical inputs coded in their spec order)" if any(
                  not d.numeric for d in spec.parameters.values()) else "") + ":", ""]
    lines += _md_table(["input", "Spearman", "p", "PRCC", "p"],
                       [[nm, r.spearman, r.spearman_p, r.prcc, r.prcc_p]
                        for nm, r in ranking.iterrows()])
    summary["rank_correlations"] = ranking.reset_index().to_dict(orient="records")
    if spec.design == "saltelli":
        lines += ["", f"### Sobol indices of {metric} (SALib)", ""]
        try:
            si = sobol_indices(res, metric, confidence=confidence)
            lines += _md_table(["input", "S1", "S1 conf", "ST", "ST conf"],
                               [[nm, r.S1, r.S1_conf, r.ST, r.ST_conf] for nm, r in si.iterrows()])
            summary["sobol"] = si.reset_index().to_dict(orient="records")
        except ValueError as e:
            lines += [f"Not computed: {e}."]

    figs = {"histogram.png": plot_histogram(res, metric, threshold=threshold),
            "scatter.png": plot_scatter(res, metric, threshold=threshold),
            "sensitivity.png": plot_sensitivity(ranking, title=f"sensitivity of {metric}")}
    for fname, fig in figs.items():
        _save(fig, out / "figures" / fname)
    lines += ["", "## Figures", "", f"![histogram of {metric}](figures/histogram.png)", "",
              f"![{metric} against each input](figures/scatter.png)", "",
              "![sensitivity ranking](figures/sensitivity.png)", ""]
    path = out / "report.md"
    path.write_text("\n".join(lines))
    (out / "summary.json").write_text(json.dumps(_json_ready(summary), indent=1) + "\n")
    return path


def _base_value(base: Any, name: str) -> Any:
    from ._common import INDEXED_NAME as _INDEXED

    m = _INDEXED.match(name)
    if m:
        return base.get(m["path"])[int(m["i"])]
    v = base.get(name)
    return v.name if name == "lining" else v
