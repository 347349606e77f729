"""Hydra callbacks: name each job that failed, print the Table I layout of a sweep when it ends."""

from __future__ import annotations

from pathlib import Path

from hydra.core.utils import JobReturn, JobStatus
from hydra.experimental.callback import Callback
from omegaconf import DictConfig

from experiments import report


class PrintTable(Callback):
    """After a multirun, render the sweep's trials as the paper's Table I (markdown + files)."""

    def on_multirun_end(self, config: DictConfig, **kwargs) -> None:
        sweep_dir = Path(config.hydra.sweep.dir)
        if not report.find_job_dirs([sweep_dir]):
            return
        table = report.load_trials([sweep_dir])
        cells = report.summarize(table)
        settings = report.settings_note(table)
        contact = report.shows_contact(table)
        paths = report.write(cells, sweep_dir / "table1", settings=settings, contact=contact)
        print()
        print(report.render_markdown(cells, settings=settings, contact=contact))
        print("table and figure: " + ", ".join(map(str, paths)))


class ReportFailure(Callback):
    """A job that raised prints one line naming it and its error as it ends (in its own
    process under a parallel launcher); the sweep's other jobs run on and keep their trials, and
    Hydra raises the first failure once all have ended."""

    def on_job_end(self, config: DictConfig, job_return: JobReturn, **kwargs) -> None:
        if job_return.status != JobStatus.FAILED:
            return
        name = config.hydra.job.override_dirname or config.hydra.job.name
        try:
            _ = job_return.return_value  # a failed job's value is its exception, raised here
        except BaseException as err:  # noqa: BLE001 (reported, and Hydra raises it again)
            print(f"job failed: {name}: {type(err).__name__}: {err}", flush=True)
