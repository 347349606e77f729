"""Hydra callbacks: print the Table I layout of a sweep when it ends."""

from __future__ import annotations

from pathlib import Path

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
