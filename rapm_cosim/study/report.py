"""The write-ups of the shipped studies: each runs its studies and writes their table
(``table.csv``), its summary (``summary.md``) and its figures (:mod:`rapm_cosim.study.plots`)
into one folder. Nothing here prints.

How the studies run (the base, the executor, the workers) comes from a :class:`Runner`:
``rapm-cosim study ...`` and ``rapm-cosim tune`` pass :class:`rapm_cosim.app.studies.Exec`.
"""

from __future__ import annotations

import json
import logging
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

from rapm_cosim.common.atomic import atomic_write_text
from rapm_cosim.study import catalog, plots
from rapm_cosim.study.engine import BatchResult, Progress
from rapm_cosim.study.execute import Base, Bundle
from rapm_cosim.study.fair import MatchedGains, ctc_poles, matched_ctc, robust_gain_profile, sensitivity
from rapm_cosim.study.spec import ControllerSpec, Study
from rapm_cosim.study.tables import (
    CONFIDENCE,
    break_points,
    broken,
    summarize,
    summary_markdown,
    sweep_markdown,
    sweep_rows,
    verdicts,
)
from rapm_cosim.study.tune import HELD_OUT, STOP_TIME, TRAINING, WEIGHTS
from rapm_cosim.study.tune_search import METHOD, POPSIZE, StopRule

log = logging.getLogger(__name__)

#: how the statistics of every table are taken (:mod:`rapm_cosim.study.tables`)
STATISTICS = (f"Statistics over the clean runs (completed, within 5 cm, not saturating; `used` counts them): "
              f"failed, unbounded and saturating runs are counted in their columns and left out of the median, "
              f"p95 and max; the median's {CONFIDENCE:.0%} CI is a percentile bootstrap (scipy.stats.bootstrap, "
              "9999 resamples, seed 0).\n")


class Runner(Protocol):
    """How a write-up runs its studies."""

    @property
    def base(self) -> str:
        """The base's name in the summaries (``inprocess``, ``fmu`` or a system file)."""
        ...

    @property
    def workers(self) -> int: ...

    @property
    def scheduler(self) -> str | None: ...

    @property
    def progress(self) -> Progress | None: ...

    @property
    def overwrite(self) -> bool:
        """Replace another study's results in the output folders (else refused)."""
        ...

    def resolve(self) -> tuple[Base, Bundle | None]:
        """The base the studies run on, and its bundle (FMU bases)."""
        ...

    def executor(self) -> str:
        """``serial``, ``pool`` or ``dask``."""
        ...

    def run(self, study: Study, out: Path) -> BatchResult:
        """Run ``study`` into folder ``out`` (resuming what is there)."""
        ...


@dataclass
class StudyReport:
    """What a write-up wrote: its folder, its summary (markdown), its figures and tables, and
    the number of failed runs."""

    out_dir: Path
    markdown: str
    figures: list[Path]
    tables: list[Path]
    failed: int


#: a write-up's claim on its folder: what it is and the fingerprint of its arguments
REPORT_FILE = "report.json"


def _claim(out: Path, kind: str, spec: Mapping[str, Any], ex: Runner) -> None:
    """Refuse ``out`` when it holds another write-up (another kind, or other arguments)
    unless ``ex.overwrite``; then mark it as this one's (``report.json``). Decided under the
    folder's lock: nothing is removed while another process (a batch in it) holds it."""
    import hashlib

    from rapm_cosim.common.locks import locked
    from rapm_cosim.study.engine import claim_folder

    doc = {"report": kind, "base": ex.base, "spec": dict(spec)}
    fp = hashlib.sha256(json.dumps(doc, sort_keys=True, default=repr).encode()).hexdigest()[:16]
    with locked(out, "study"):
        claim_folder(out, fp, kind, ex.overwrite, (REPORT_FILE, "summary.md"), status_file=REPORT_FILE,
                     settings=json.loads(json.dumps(doc["spec"], default=repr)))
        _write(out, REPORT_FILE, json.dumps({**doc, "fingerprint": fp}, indent=2, sort_keys=True, default=repr)
               + "\n")


def _write(out: Path, name: str, text: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    p = out / name
    atomic_write_text(p, text)
    return p


def _breaks(rows: Sequence[Mapping[str, Any]]) -> str:
    """Where each controller of a sweep breaks (:func:`~rapm_cosim.study.tables.break_points`), one phrase."""
    return "; ".join(f"{c}: " + ("not in the range" if b is None else f"{b[0]:g} ({b[1]})")
                     for c, b in break_points(rows).items())


def run_montecarlo(out: Path, ex: Runner, runs: int = 30, seed: int = catalog.MC_SEED,
                   controllers: Sequence[str] = catalog.MC_CONTROLLERS, stop_time: float | None = None) -> StudyReport:
    """The Monte Carlo of the paper's claim: table.csv, summary.md, montecarlo.png."""
    _claim(out, "montecarlo", {"runs": runs, "seed": seed, "controllers": list(controllers), "stop_time": stop_time},
           ex)
    study = catalog.montecarlo(runs, seed, controllers, stop_time)
    res = ex.run(study, out)
    rows = summarize(res.records)
    md = (f"Monte Carlo: {runs} sampled plants (seed {seed}), stop time "
          f"{'default' if stop_time is None else stop_time} s, base {ex.base}\n\n" + summary_markdown(rows))
    fig = plots.montecarlo_figure(res.records, out / "montecarlo.png", f"Monte Carlo, {runs} plants")
    return StudyReport(out, md, [fig], [res.table, _write(out, "summary.md", md)], res.failed)


def _controller_line(names: Sequence[str | ControllerSpec], wanted: Sequence[str]) -> str:
    """Which controllers a write-up compares, and which of ``wanted`` the registry does not have."""
    labels = [c.label if isinstance(c, ControllerSpec) else c for c in names]
    missing = [n for n in wanted if n not in labels]
    line = f"Controllers: {', '.join(labels)}"
    if missing:
        log.info("not registered in this checkout, left out: %s", ", ".join(missing))
        line += f" ({', '.join(missing)}: not registered in this checkout, left out)"
    return line + ".\n"


def run_sweep(out: Path, ex: Runner, kinds: Sequence[str] = tuple(catalog.SWEEPS), plants: int = catalog.SWEEP_PLANTS,
              seed: int = catalog.MC_SEED,
              controllers: Sequence[str | ControllerSpec] = catalog.registered(catalog.SWEEP_CONTROLLERS),
              stop_time: float | None = None, values: dict[str, Sequence[Any]] | None = None) -> StudyReport:
    """Sensitivity sweeps (h, omega, noise, payload): per sweep a table, a summary and a figure."""
    _claim(out, "sweep", {"kinds": list(kinds), "plants": plants, "seed": seed, "controllers": list(controllers),
                          "stop_time": stop_time, "values": values}, ex)
    parts = [_controller_line(controllers, catalog.SWEEP_CONTROLLERS) + "\n" + STATISTICS]
    figs, tables, failed = [], [], 0
    for kind in kinds:
        study = catalog.sweep(kind, plants, seed, controllers, (values or {}).get(kind), stop_time)
        res = ex.run(study, out / kind)
        param, _, label = catalog.SWEEPS[kind]
        rows = sweep_rows(res.records, param)
        text = sweep_markdown(rows, param)
        text += ("\nWhere each controller breaks (first value where half the runs or more fail, exceed 5 cm or "
                 f"saturate): {_breaks(rows)}\n")
        text += _losses(res.records, param, label=label)
        parts.append(f"### Sweep {kind}: {label}, {plants} plants per value\n\n{text}")
        figs.append(plots.sweep_figure(rows, out / f"sweep_{kind}.png", label, f"sweep {kind}"))
        tables.append(res.table)
        failed += res.failed
    md = "\n".join(parts)
    tables.append(_write(out, "summary.md", md))
    return StudyReport(out, md, figs, tables, failed)


def _fmt_value(v: Any) -> str:
    if v == ():
        return "the Monte Carlo plants"
    return "(" + ", ".join(f"{x:g}" for x in v) + ")" if isinstance(v, tuple) else f"{v:g}"


def _losses(records: Sequence[Mapping[str, Any]], param: str | Sequence[str], ref: str = "rafsmsc",
            label: str | None = None) -> str:
    """Where ``ref`` loses, wins and ties against each other controller (:func:`~rapm_cosim.study.tables.compare`),
    one line per controller; empty when ``ref`` is not in the records."""
    name = label or (param if isinstance(param, str) else "(" + ", ".join(param) + ")")
    found = verdicts(records, param, ref)
    if not found:
        return ""
    lines = [f"\nWhere {ref} loses ({name}; a loss: more of its runs saturate or fail, or with as many, on the "
             f"plants clean for both, the {CONFIDENCE:.0%} CI of the median of its RMS tracking error over the "
             "other's, plant by plant, wholly above 1; a CI that holds 1 is a tie):\n"]
    for other, vs in found.items():
        by: dict[str, list[str]] = {}
        for value, verdict, why in vs:
            text = _fmt_value(value) + (f" ({why})" if verdict == "loses" else "")
            by.setdefault(verdict, []).append(text)
        parts = [f"{verdict} at {', '.join(by[verdict])}" for verdict in ("loses", "wins", "ties", "both break")
                 if verdict in by]
        if "loses" not in by:
            parts.insert(0, "never loses")
        lines.append(f"- against {other}: " + "; ".join(parts) + "\n")
    return "".join(lines)


def _matched_head(m: MatchedGains) -> str:
    p1, p2 = ctc_poles(m.kp, m.kd)
    return (f"Matched CTC (computed by rapm_cosim.study.fair.matched_ctc): eigenvalues of M_e over the rose "
            f"{m.lam_min:.3f}..{m.lam_max:.3f} kg (mean {m.lam_mean:.3f}); RAFSMSC A = {m.A:g} /s; small-signal "
            f"gain of the sliding term K_eff = {m.k_eff:.1f} N s/m (secant at +-{m.secant:g} s_scale) and of the "
            f"robust term g = {m.k_robust:.1f} N s/m (the mean eigenvalue over the path of (rho/delta_r) Y Y^T at "
            f"omega = {m.omega:g}), so K_tot = {m.k_total:.1f} N s/m and p = K_tot / mean(lambda) = {m.p:.0f} rad/s "
            f"(the poles of M_e^-1 (K_eff I + G) over the path: {m.p_min:.0f}..{m.p_max:.0f}); Kp = A p = "
            f"{m.kp:.0f}, Kd = A + p = {m.kd:.0f} (poles {p1:.1f}, {p2:.1f} rad/s; the paper's CTC 900/150 has "
            "-6.3, -143.7).\n\n")


def _robust_profile_md() -> str:
    lines = ["#### The robust term's small-signal gain on the path\n",
             "G = (rho / delta_r) Y Y^T (the derivative of Y r at s = 0), on the desired path with the controller's "
             "model (it holds no plant parameter); it grows as omega^4.\n",
             "| omega [rad/s] | largest eigenvalue median / max [N s/m] | mean eigenvalue [N s/m] |", "|---|---|---|"]
    for r in robust_gain_profile():
        lines.append(f"| {r['omega']:g} | {r['max_eig_median']:.1f} / {r['max_eig_max']:.1f} | "
                     f"{r['mean_eig_mean']:.1f} |")
    return "\n".join(lines) + "\n"


def _variant(m: MatchedGains) -> str:
    return f"secant {m.secant:g}, robust {m.robust}, {m.averaging}"


def _sensitivity_md(variants: Sequence[MatchedGains], rows: Sequence[Mapping[str, Any]]) -> str:
    """How the matched gains, and the matched CTC's RMS tracking on the Monte Carlo plants, move with the
    secant point, the robust gain and the averaging."""
    ref = variants[0]
    stats = {r["controller"]: r for r in rows}
    lines = ["#### How the matched gains move with the choices\n",
             "Secant point (fraction of s_scale of K_eff's secant), robust gain (`mean`: the mean eigenvalue of G "
             "over the path; `median-max`: the median of its largest, the worst direction; `none`: neglected) and "
             "averaging (`gain/mean-lambda`: K_tot / mean(lambda(M_e)); `mean-pole`: the mean over the path of the "
             "eigenvalues of M_e^-1 (K_eff I + G)). The first row is the matched CTC above; RMS tracking over the "
             f"Monte Carlo plants ({STATISTICS_SHORT}).\n",
             "| variant | K_eff [N s/m] | g [N s/m] | p [rad/s] | Kp | Kd | Kp vs first row | RMS tracking median "
             f"[mm] | {CONFIDENCE:.0%} CI [mm] | saturating |", "|---|---|---|---|---|---|---|---|---|---|"]
    for i, m in enumerate(variants):
        r = stats.get(f"variant-{i}")
        med = "n/a" if r is None else f"{r['rms_e_median'] * 1e3:.3g}"
        ci = "n/a" if r is None else f"{r['rms_e_ci'][0] * 1e3:.3g} .. {r['rms_e_ci'][1] * 1e3:.3g}"
        sat = "n/a" if r is None else f"{r['saturated']}/{r['n']}"
        lines.append(f"| {_variant(m)} | {m.k_eff:.1f} | {m.k_robust:.1f} | {m.p:.1f} | {m.kp:.0f} | {m.kd:.0f} | "
                     f"{100 * (m.kp / ref.kp - 1):+.1f} % | {med} | {ci} | {sat} |")
    return "\n".join(lines) + "\n"


STATISTICS_SHORT = "median and its bootstrap CI over the clean runs"


def run_fair(out: Path, ex: Runner, runs: int = 30, plants: int = catalog.SWEEP_PLANTS, stop_time: float | None = None,
             sweeps: Sequence[str] = ("omega", "h")) -> StudyReport:
    """RAFSMSC vs a CTC with its linearised poles (computed, the robust term's gain included), over the
    Monte Carlo set and sweeps; how the matched gains move with the choices behind them."""
    _claim(out, "fair", {"runs": runs, "plants": plants, "stop_time": stop_time, "sweeps": list(sweeps),
                         "matched": "issue19"}, ex)
    variants = sensitivity()
    m = variants[0]
    spec = ControllerSpec(catalog.MATCHED, "ctc", m.ctc_params())
    ctrls = [ControllerSpec("rafsmsc", "rafsmsc"), spec, ControllerSpec("ctc", "ctc")]
    mc = ex.run(catalog.montecarlo(runs, catalog.MC_SEED, ctrls, stop_time), out / "montecarlo")
    md = (_matched_head(m) + STATISTICS + f"\n#### Monte Carlo ({runs} plants)\n\n"
          + summary_markdown(summarize(mc.records), ci=True))
    md += _losses(mc.records, (), label="omega = 1, h = 1 ms")
    sens = ex.run(catalog.montecarlo(runs, catalog.MC_SEED, [ControllerSpec(f"variant-{i}", "ctc", v.ctc_params())
                                                              for i, v in enumerate(variants)], stop_time),
                  out / "sensitivity")
    md += "\n" + _robust_profile_md() + "\n" + _sensitivity_md(variants, summarize(sens.records))
    figs = [plots.montecarlo_figure(mc.records, out / "fair_montecarlo.png", "fair comparison, Monte Carlo")]
    tables = [mc.table, sens.table]
    failed = mc.failed + sens.failed
    for kind in sweeps:
        res = ex.run(catalog.sweep(kind, plants, catalog.MC_SEED, ctrls, None, stop_time), out / kind)
        param, _, label = catalog.SWEEPS[kind]
        rows = sweep_rows(res.records, param)
        fewer = ("" if plants >= catalog.SWEEP_PLANTS else
                 f"{plants} plants per value (`--plants {plants}`), fewer than the default {catalog.SWEEP_PLANTS}: "
                 f"for {catalog.SWEEP_PLANTS} plants at h in {{1, 3, 4, 5}} ms x omega in {{1, 2, 2.5, 3}} see "
                 "`rapm-cosim study grid` (docs/studies/grid.md).\n\n")
        md += (f"\n#### Sweep {kind} ({plants} plants per value)\n\n" + fewer + sweep_markdown(rows, param)
               + f"\nBreaks: {_breaks(rows)}\n" + _losses(res.records, param))
        figs.append(plots.sweep_figure(rows, out / f"fair_sweep_{kind}.png", label, f"fair comparison, {kind}"))
        tables.append(res.table)
        failed += res.failed
    atomic_write_text(out / "matched_ctc.json", json.dumps(m.to_dict(), indent=2) + "\n")
    tables.append(_write(out, "summary.md", md))
    return StudyReport(out, md, figs, tables, failed)


def _grid_breaks(rows: Sequence[Mapping[str, Any]]) -> str:
    """Per controller and h: the first omega where it breaks (:func:`~rapm_cosim.study.tables.broken`)."""
    first: dict[str, dict[Any, Any]] = {}
    for r in rows:  # sorted by controller, then (h, omega)
        c, (h, w) = r["controller"], r["value"]
        per_h = first.setdefault(c, {})
        if broken(r) is not None and h not in per_h:
            per_h[h] = (w, broken(r))
    return "; ".join(f"{c}: " + (", ".join(f"h = {h:g} from omega = {w:g} ({why})" for h, (w, why) in per_h.items())
                                 or "never in the grid") for c, per_h in first.items())


def run_grid(out: Path, ex: Runner, plants: int = catalog.SWEEP_PLANTS, seed: int = catalog.MC_SEED,
             controllers: Sequence[str] = catalog.GRID_CONTROLLERS, stop_time: float | None = None,
             values: Mapping[str, Sequence[Any]] | None = None) -> StudyReport:
    """The h x omega grid (issue 19): saturation counts, median, p95 and the median's CI per controller and
    point, where each breaks and where the RAFSMSC loses. ``controllers``: registry names and
    ``ctc-matched`` (the matched CTC); names not registered in this checkout are left out (said in the
    summary)."""
    names = catalog.registered(controllers, extra=(catalog.MATCHED,))
    vals = {k: list(v) for k, v in (values or catalog.GRID).items()}
    _claim(out, "grid", {"plants": plants, "seed": seed, "controllers": list(names), "stop_time": stop_time,
                         "values": vals}, ex)
    m = matched_ctc()
    specs = [ControllerSpec(n, "ctc", m.ctc_params()) if n == catalog.MATCHED else ControllerSpec(n, n) for n in names]
    res = ex.run(catalog.grid(specs, plants, seed, vals, stop_time), out)
    params = tuple(vals)
    rows = sweep_rows(res.records, params)
    md = (f"### Grid {' x '.join(params)}, {plants} plants per point (seed {seed}), base {ex.base}\n\n"
          + _controller_line(names, controllers)
          + f"The matched CTC: Kp = {m.kp:.0f}, Kd = {m.kd:.0f} (docs/studies/fair.md); the other controllers "
            "with their registry defaults.\n\n" + STATISTICS + "\n" + sweep_markdown(rows, params)
          + "\nWhere each controller breaks (half the runs or more fail, exceed 5 cm or saturate): "
          + _grid_breaks(rows) + "\n" + _losses(res.records, params))
    return StudyReport(out, md, [], [res.table, _write(out, "summary.md", md)], res.failed)


def run_tune(out: Path, ex: Runner, controllers: Sequence[str] | None = None, popsize: int = POPSIZE,
             maxiter: int = StopRule.maxiter, plants: int = TRAINING.plants, held_out: int = HELD_OUT.plants,
             stop_time: float | None = STOP_TIME,
             weights: Sequence[float] = WEIGHTS, conditions: Sequence[Any] | None = None,
             tol: float = StopRule.tol, patience: int = StopRule.patience, method: str = METHOD,
             test: str = StopRule.test) -> StudyReport:
    """Tune each controller under the same budget at each condition (:func:`rapm_cosim.study.tune_run.run_tune`;
    default: the five tunable controllers, the three conditions of :data:`rapm_cosim.study.tune.CONDITIONS`).
    Bad names, weights, conditions or stop rules are refused before the folder is claimed."""
    from rapm_cosim.study.tune import CONDITIONS, TUNABLE, check_controllers
    from rapm_cosim.study.tune_run import check_conditions, check_weights
    from rapm_cosim.study.tune_run import run_tune as run
    from rapm_cosim.study.tune_search import check_method, search_settings

    ctrls = check_controllers(TUNABLE if controllers is None else controllers)
    ws = check_weights(weights)
    conds = check_conditions(CONDITIONS if conditions is None else conditions)
    StopRule(maxiter, tol, patience, test)
    check_method(method)
    _claim(out, "tune", {"controllers": list(ctrls), "popsize": popsize, "maxiter": maxiter, "plants": plants,
                         "held_out": held_out, "stop_time": stop_time, "weights": ws,
                         "conditions": [[c.h, c.omega] for c in conds], "tol": tol, "patience": patience,
                         **search_settings(method, test)}, ex)
    return StudyReport(out, *run(out, ex, ctrls, popsize, maxiter, plants, held_out, stop_time, ws, conds, tol,
                                 patience, method, test))


def run_tune_check(out: Path, ex: Runner, controllers: Sequence[str] | None = None, popsize: int = POPSIZE,
                   maxiter: int = StopRule.maxiter, plants: int = TRAINING.plants, stop_time: float | None = STOP_TIME,
                   weights: Sequence[float] = WEIGHTS, conditions: Sequence[Any] | None = None,
                   tol: float = StopRule.tol, patience: int = StopRule.patience, grid_points: int | None = None,
                   restarts: int | None = None, method: str = METHOD, test: str = StopRule.test,
                   reuse: Sequence[Path] = ()) -> StudyReport:
    """The checks of the tuner's answer (:mod:`rapm_cosim.study.tune_check`) with ``tune``'s
    budget and training set: the grid reference for the CTC family, restarts for the others;
    ``check.md`` in ``out``. The most training runs it needs is logged first. ``reuse``:
    folders of earlier tunings or checks whose training runs are read, not run again
    (:func:`rapm_cosim.study.tune_check.reuse_runs`)."""
    import logging

    from rapm_cosim.common.errors import ParameterError
    from rapm_cosim.study import tune_check as tc
    from rapm_cosim.study.tune import CONDITIONS, TUNABLE, check_controllers, sets
    from rapm_cosim.study.tune_run import check_conditions, check_weights
    from rapm_cosim.study.tune_search import check_method, describe_search, search_settings

    ctrls = check_controllers(TUNABLE if controllers is None else controllers)
    ws = check_weights(weights)
    conds = check_conditions(CONDITIONS if conditions is None else conditions)
    rule = StopRule(maxiter, tol, patience, test)
    check_method(method)
    n_restarts = tc.RESTARTS if restarts is None else restarts
    if not (isinstance(n_restarts, int) and n_restarts >= 2):
        raise ParameterError("restarts", n_restarts, "an integer >= 2")
    if grid_points is not None and not (isinstance(grid_points, int) and grid_points >= 2):
        raise ParameterError("grid_points", grid_points, "an integer >= 2")
    tc.check_reuse(reuse)
    train, _hold = sets(plants, 1, stop_time)
    _claim(out, "tune-check", {"controllers": list(ctrls), "popsize": popsize, "maxiter": maxiter, "plants": plants,
                               "stop_time": stop_time, "weights": ws, "conditions": [[c.h, c.omega] for c in conds],
                               "tol": tol, "patience": patience, "grid_points": grid_points,
                               "restarts": n_restarts, **search_settings(method, test)}, ex)
    most = tc.cost(ctrls, conds, ws, popsize=popsize, maxiter=maxiter, training=train, restarts=n_restarts)
    logging.getLogger(__name__).info("tune check: at most %d training runs beyond the tuner's own (grid %d, "
                                     "restarts %d)", most["runs"], most["grid_runs"], most["restart_runs"])
    base, bundle = ex.resolve()
    check = tc.check_tuning(ctrls, conds, ws, base, out, popsize=popsize, rule=rule, method=method, training=train,
                            reuse=reuse, grid_points=grid_points, restarts=n_restarts, bundle=bundle, executor=ex.executor(),
                            workers=ex.workers, scheduler=ex.scheduler, overwrite=ex.overwrite)
    md = "\n".join(["### Is the tuner's answer checked?", "", f"Training set: {train.describe()}; search: "
                    f"{describe_search(method, popsize)}; stop rule: {rule.describe()}.", "", *check.markdown()]) + "\n"
    path = out / "check.md"
    from rapm_cosim.common.atomic import atomic_write_text

    atomic_write_text(path, md)
    return StudyReport(out, md, [], [path], 0)


def run_file(path: Path, out: Path, ex: Runner) -> StudyReport:
    """Any study file (TOML/JSON): table, summary per controller (per controller and grid point
    when the study has a grid) and a figure of the same groups."""
    from rapm_cosim.study.spec import load_study

    study = load_study(path)
    _claim(out, "study", {"study": study.fingerprint()}, ex)
    res = ex.run(study, out)
    records = res.records
    by = "controller"
    if study.grid:
        by = "controller @ grid point"
        records = [{**r, by: f"{r['controller']} @ " + ", ".join(
            f"{name} = {r.get('params', {}).get(name)!r}" for name in study.grid)} for r in records]
    md = summary_markdown(summarize(records, by=by), by=by)
    if study.grid and study.distributions and study.samples < catalog.SWEEP_PLANTS:
        md = (f"{study.samples} sampled plant{'s' if study.samples > 1 else ''} per grid point (`samples = "
              f"{study.samples}`), fewer than the {catalog.SWEEP_PLANTS} of the study commands' sweeps: each "
              f"point's median and p95 rest on {study.samples} run{'s' if study.samples > 1 else ''}.\n\n" + md)
    fig = plots.montecarlo_figure([{**r, "controller": r[by]} for r in records], out / "study.png",
                                  f"{study.name}: {len(records)} runs")
    return StudyReport(out, md, [fig], [res.table, _write(out, "summary.md", md)], res.failed)
