"""The ``rapm-cosim study ...`` and ``rapm-cosim tune`` commands: run a shipped study through the
batch engine and write its table, its summary (markdown) and its figures. Nothing here prints.
"""

from __future__ import annotations

import contextlib
import json
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.common.files import atomic_write_text
from rapm_cosim.study import catalog, plots
from rapm_cosim.study.engine import BatchResult, Progress, run_batch
from rapm_cosim.study.execute import Base, Bundle, InProcessBase, bundle_from_system
from rapm_cosim.study.fair import ctc_poles, matched_ctc
from rapm_cosim.study.spec import ControllerSpec, Study


@dataclass
class Exec:
    """How to run: base (inprocess, fmu or a path) and executor."""

    base: str = "inprocess"
    fmu_dir: Path = Path("fmus")
    workers: int = 1
    scheduler: str | None = None
    dask: bool = False
    keep_results: bool = False
    progress: Progress | None = None
    log: Callable[[str], None] = field(default=lambda m: None)

    def resolve(self) -> tuple[Base, Bundle | None]:
        if self.base == "inprocess":
            return InProcessBase(), None
        if self.base == "fmu":
            from rapm_cosim.app.systems import write_shipped_ssd
            from rapm_cosim.build.fmus import ensure_fmus

            ensure_fmus(self.fmu_dir)
            path = write_shipped_ssd("rose-rafsmsc", self.fmu_dir)
            return bundle_from_system(path)
        if Path(self.base).is_file():
            return bundle_from_system(self.base)
        raise ParameterError("base", self.base, "inprocess, fmu (the shipped FMUs) or an existing .ssd/.ssp")

    def executor(self) -> str:
        if self.scheduler is not None or self.dask:
            return "dask"
        return "serial" if self.workers <= 1 else "pool"

    @contextlib.contextmanager
    def session(self) -> Iterator[Exec]:
        """Keep one Dask LocalCluster for every batch run inside (``dask`` without a
        ``scheduler``); otherwise nothing to keep."""
        if not (self.dask and self.scheduler is None):
            yield self
            return
        from rapm_cosim.study.engine import local_dask_cluster

        with local_dask_cluster(self.workers) as address:
            self.scheduler = address
            try:
                yield self
            finally:
                self.scheduler = None

    def run(self, study: Study, out: Path) -> BatchResult:
        base, bundle = self.resolve()
        return run_batch(study, base, out, bundle=bundle, executor=self.executor(), workers=self.workers,
                         scheduler=self.scheduler, keep_results=self.keep_results, progress=self.progress)


@dataclass
class StudyReport:
    out_dir: Path
    markdown: str
    figures: list[Path]
    tables: list[Path]
    failed: int


def _write(out: Path, name: str, text: str) -> Path:
    out.mkdir(parents=True, exist_ok=True)
    p = out / name
    atomic_write_text(p, text)
    return p


def run_montecarlo(out: Path, ex: Exec, runs: int = 30, seed: int = catalog.MC_SEED,
                   controllers: Sequence[str] = catalog.MC_CONTROLLERS, stop_time: float | None = None) -> StudyReport:
    """The Monte Carlo of the paper's claim: table.csv, summary.md, montecarlo.png."""
    study = catalog.montecarlo(runs, seed, controllers, stop_time)
    res = ex.run(study, out)
    rows = catalog.summarize(res.records)
    md = (f"Monte Carlo: {runs} sampled plants (seed {seed}), stop time "
          f"{'default' if stop_time is None else stop_time} s, base {ex.base}\n\n" + catalog.summary_markdown(rows))
    fig = plots.montecarlo_figure(res.records, out / "montecarlo.png", f"Monte Carlo, {runs} plants")
    return StudyReport(out, md, [fig], [res.table, _write(out, "summary.md", md)], res.failed)


def run_sweep(out: Path, ex: Exec, kinds: Sequence[str] = tuple(catalog.SWEEPS), plants: int = 5,
              seed: int = catalog.MC_SEED, controllers: Sequence[str | ControllerSpec] = ("ctc", "rafsmsc"),
              stop_time: float | None = None, values: dict[str, Sequence[Any]] | None = None) -> StudyReport:
    """Sensitivity sweeps (h, omega, noise, payload): per sweep a table, a summary and a figure."""
    parts, figs, tables, failed = [], [], [], 0
    for kind in kinds:
        study = catalog.sweep(kind, plants, seed, controllers, (values or {}).get(kind), stop_time)
        res = ex.run(study, out / kind)
        param, _, label = catalog.SWEEPS[kind]
        rows = catalog.sweep_rows(res.records, param)
        brk = catalog.break_points(rows)
        text = catalog.sweep_markdown(rows, param)
        text += "\nWhere each controller breaks (first value where half the runs or more fail, exceed 5 cm or " \
                "saturate): " + "; ".join(f"{c}: " + ("not in the range" if b is None else f"{b[0]:g} ({b[1]})")
                                          for c, b in brk.items()) + "\n"
        parts.append(f"### Sweep {kind}: {label}, {plants} plants per value\n\n{text}")
        figs.append(plots.sweep_figure(rows, out / f"sweep_{kind}.png", label, f"sweep {kind}"))
        tables.append(res.table)
        failed += res.failed
    md = "\n".join(parts)
    tables.append(_write(out, "summary.md", md))
    return StudyReport(out, md, figs, tables, failed)


def run_fair(out: Path, ex: Exec, runs: int = 30, plants: int = 5, stop_time: float | None = None,
             sweeps: Sequence[str] = ("omega", "h")) -> StudyReport:
    """RAFSMSC vs a CTC with its linearised poles (computed), over the Monte Carlo set and sweeps."""
    m = matched_ctc()
    spec = ControllerSpec("ctc-matched", "ctc", m.ctc_params())
    ctrls = [ControllerSpec("rafsmsc", "rafsmsc"), spec, ControllerSpec("ctc", "ctc")]
    p1, p2 = ctc_poles(m.kp, m.kd)
    head = (f"Matched CTC (computed by rapm_cosim.study.fair.matched_ctc): eigenvalues of M_e over the rose "
            f"{m.lam_min:.3f}..{m.lam_max:.3f} kg (mean {m.lam_mean:.3f}); RAFSMSC A = {m.A:g} /s, small-signal "
            f"sliding gain K_eff = {m.k_eff:.1f} N s/m, so K_eff/lambda = {m.p_min:.0f}..{m.p_max:.0f} rad/s "
            f"(mean {m.p_mean:.0f}); Kp = A p = {m.kp:.0f}, Kd = A + p = {m.kd:.0f} (poles {p1:.1f}, {p2:.1f} "
            f"rad/s; the paper's CTC 900/150 has -6.3, -143.7).\n\n")
    mc = ex.run(catalog.montecarlo(runs, catalog.MC_SEED, ctrls, stop_time), out / "montecarlo")
    md = head + f"#### Monte Carlo ({runs} plants)\n\n" + catalog.summary_markdown(catalog.summarize(mc.records))
    figs = [plots.montecarlo_figure(mc.records, out / "fair_montecarlo.png", "fair comparison, Monte Carlo")]
    tables = [mc.table]
    failed = mc.failed
    for kind in sweeps:
        res = ex.run(catalog.sweep(kind, plants, catalog.MC_SEED, ctrls, None, stop_time), out / kind)
        param, _, label = catalog.SWEEPS[kind]
        rows = catalog.sweep_rows(res.records, param)
        brk = catalog.break_points(rows)
        md += (f"\n#### Sweep {kind} ({plants} plants per value)\n\n" + catalog.sweep_markdown(rows, param)
               + "\nBreaks: " + "; ".join(f"{c}: " + ("not in the range" if b is None else f"{b[0]:g} ({b[1]})")
                                        for c, b in brk.items()) + "\n")
        figs.append(plots.sweep_figure(rows, out / f"fair_sweep_{kind}.png", label, f"fair comparison, {kind}"))
        tables.append(res.table)
        failed += res.failed
    atomic_write_text(out / "matched_ctc.json", json.dumps(m.__dict__, indent=2) + "\n")
    tables.append(_write(out, "summary.md", md))
    return StudyReport(out, md, figs, tables, failed)


def run_tune(out: Path, ex: Exec, controllers: Sequence[str] = ("ctc", "rafsmsc"), popsize: int = 12,
             maxiter: int = 3, plants: int = 3, held_out: int = 10, stop_time: float | None = 3.14159,
             held_out_stop: float | None = None) -> StudyReport:
    """Tune each controller under the same budget; .ssv per controller; held-out comparison."""
    from rapm_cosim.master.ssp import write_parameter_values
    from rapm_cosim.study.tune import held_out_study, tune

    base, bundle = ex.resolve()
    specs = []
    lines = [f"Tuning budget per controller: differential evolution, population {popsize}, {maxiter} "
             f"generations, training set {plants} plants x (no noise, noise 10 um / 1 mm/s), stop time "
             f"{stop_time} s; objective J = mean(RMS tracking + RMS contour)/1 mm + mean TV(tau) rate/(1000 N m/s), "
             f"hard constraint: no saturation, failure or 5 cm excursion.\n",
             "| controller | J default (training) | J tuned (training) | evaluations | tuned values |",
             "|---|---|---|---|---|"]
    figs: list[Path] = []
    tables: list[Path] = []
    for c in controllers:
        r = tune(c, base, out / "training", popsize=popsize, maxiter=maxiter, plants=plants, stop_time=stop_time,
                 bundle=bundle, executor=ex.executor(), workers=ex.workers, scheduler=ex.scheduler, log=ex.log)
        tables.append(write_parameter_values(dict(sorted(r.params.items())), out / f"tuned-{c}.ssv",
                                             name=f"tuned-{c}"))
        vals = ", ".join(f"{k.split('.', 1)[1]} = {v:.4g}" for k, v in sorted(r.params.items()))
        lines.append(f"| {c} | {r.default_objective:.4g} | {r.objective:.4g} | {r.evaluations} | {vals} |")
        specs += [ControllerSpec(c, c), ControllerSpec(f"{c}-tuned", c, r.params)]
    study = held_out_study(specs, held_out, held_out_stop)
    res = run_batch(study, base, out / "held-out", bundle=bundle, executor=ex.executor(), workers=ex.workers,
                    scheduler=ex.scheduler, progress=ex.progress)
    md = ("\n".join(lines) + f"\n\n#### Held-out plants ({held_out} plants, seed {catalog.HELD_OUT_SEED}, "
          "each without and with noise)\n\n" + catalog.summary_markdown(catalog.summarize(res.records)))
    figs.append(plots.montecarlo_figure(res.records, out / "tuned_held_out.png", "held-out plants"))
    tables += [res.table, _write(out, "summary.md", md)]
    return StudyReport(out, md, figs, tables, res.failed)


def run_file(path: Path, out: Path, ex: Exec) -> StudyReport:
    """Any study file (TOML/JSON): table and per-controller summary."""
    from rapm_cosim.study.spec import load_study

    study = load_study(path)
    res = ex.run(study, out)
    md = catalog.summary_markdown(catalog.summarize(res.records))
    return StudyReport(out, md, [], [res.table, _write(out, "summary.md", md)], res.failed)
