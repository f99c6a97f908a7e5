"""The ``rapm-cosim study ...`` and ``rapm-cosim tune`` commands: how their studies run
(:class:`Exec`: base, executor, workers, Dask). The write-ups (tables, summaries, figures)
are :mod:`rapm_cosim.study.report`'s. Nothing here prints.
"""

from __future__ import annotations

import contextlib
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path

from rapm_cosim.common.errors import ParameterError
from rapm_cosim.study.engine import BatchResult, Progress, run_batch
from rapm_cosim.study.execute import Base, Bundle, InProcessBase, bundle_from_system
from rapm_cosim.study.spec import Study


@dataclass
class Exec:
    """How to run: base (inprocess, fmu or a path) and executor (a
    :class:`~rapm_cosim.study.report.Runner`)."""

    base: str = "inprocess"
    fmu_dir: Path = Path("fmus")
    workers: int = 1
    scheduler: str | None = None
    dask: bool = False
    keep_results: bool = False
    progress: Progress | None = None
    overwrite: bool = False
    #: batches(name) -> the progress callback of the batch ``name`` (one bar per batch, ``tune``);
    #: None: every batch reports to ``progress``
    batches: Callable[[str], Progress | None] | None = None

    def resolve(self) -> tuple[Base, Bundle | None]:
        if self.base == "inprocess":
            return InProcessBase(), None
        if self.base == "fmu":
            from rapm_cosim.app.systems import write_shipped_ssd
            from rapm_cosim.build.fmus import ensure_fmus

            ensure_fmus(self.fmu_dir)
            path = write_shipped_ssd("rose-rafsmsc", self.fmu_dir)
            return bundle_from_system(path)
        from rapm_cosim.app.systems import system_names

        if self.base in system_names():  # a system by name: its .ssd written into fmu_dir, as build does
            from rapm_cosim.app.building import built_system
            from rapm_cosim.app.systems import write_shipped_ssd

            built_system(self.base, self.fmu_dir)
            return bundle_from_system(write_shipped_ssd(self.base, self.fmu_dir))
        if Path(self.base).is_file():
            return bundle_from_system(self.base)
        from rapm_cosim.common.validation import did_you_mean

        raise ParameterError("base", self.base, "inprocess, fmu (the shipped FMUs), a system by name "
                             f"({', '.join(system_names())}) or an existing .ssd/.ssp"
                             f"{did_you_mean(self.base, system_names())}")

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
        from rapm_cosim.study.executor_dask import local_dask_cluster

        with local_dask_cluster(self.workers) as address:
            self.scheduler = address
            try:
                yield self
            finally:
                self.scheduler = None

    def run(self, study: Study, out: Path) -> BatchResult:
        base, bundle = self.resolve()
        return run_batch(study, base, out, bundle=bundle, executor=self.executor(), workers=self.workers,
                         scheduler=self.scheduler, keep_results=self.keep_results, progress=self.progress,
                         overwrite=self.overwrite)


__all__ = ["Exec"]
