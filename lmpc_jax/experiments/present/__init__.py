"""Presentation of the experiments: figures (PNG), Markdown tables and the report's
README, drawn only from the results the experiments saved as JSON; nothing is simulated.

    python -m experiments.present [--robots rabbit digit] [--experiments report ...]
    lmpc experiment present ...

Every experiment is split in two: its compute module (`lmpc_jax.experiments.<name>`) runs
the walks and saves `results/<name>_<robot>.json` (the report: `results/report.json` and
the recorded walks of its figures, `results/report_traces_<robot>.json`), then calls its
presentation module here (`present.<name>.write`), which reads nothing but that JSON. This
command re-runs the presentation alone, e.g. after changing a figure:

  behaviours      results/behaviours_<robot>.md                        (present.behaviours)
  push_recovery   results/push_recovery_<robot>.md, _heatmap.png        (present.push_recovery)
  slope_sweep     results/slope_sweep_<robot>.md, .png                  (present.slope_sweep)
  robustness      results/robustness_<robot>.md, .png                   (present.robustness)
  report          results/README.md, fig3_slopes_<robot>.png, fig4_pushes_<robot>.png,
                  behaviours_<robot>.png (present.report, present.report_figures; also
                  `python -m experiments.report --from-results`)
"""

from __future__ import annotations

import dataclasses
import os
import sys

from lmpc_jax.robots import ROBOTS

#: experiments with a presentation, in the order they are redrawn (the report reads the others)
EXPERIMENTS = ("behaviours", "push_recovery", "slope_sweep", "robustness", "report")


def pyplot():
    """matplotlib.pyplot on the Agg backend (files only, no display)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


@dataclasses.dataclass(frozen=True)
class PresentConfig:
    """Redraw the experiments' tables and figures from their saved JSON (no simulation)."""

    robots: tuple[str, ...] = ROBOTS
    """robots whose results are redrawn"""
    experiments: tuple[str, ...] = EXPERIMENTS
    """what to redraw: behaviours, push_recovery, slope_sweep, robustness, report"""
    results: str = "results"
    """folder of the saved results (<experiment>_<robot>.json, report.json) and of the drawings"""

    def validate(self):
        from lmpc_jax.robots import get_robot

        if not self.robots:
            raise ValueError(f"robots is empty; give at least one of {', '.join(ROBOTS)}")
        for r in self.robots:
            get_robot(r)
        for e in self.experiments:
            if e not in EXPERIMENTS:
                raise ValueError(
                    f"experiment {e!r} has no presentation; choose from: {', '.join(EXPERIMENTS)}"
                )
        from lmpc_jax.safeio import check_existing_folder

        check_existing_folder(self.results, "--results")


def run(cfg: PresentConfig, log=print) -> list[str]:
    """Redraw what cfg asks for from the JSON files in cfg.results; returns the files
    written. A missing results file is reported and skipped."""
    import importlib

    from lmpc_jax.experiments._common import read_json

    files = []
    for name in cfg.experiments:
        if name == "report":
            continue
        mod = importlib.import_module(f"lmpc_jax.experiments.present.{name}")
        for r in cfg.robots:
            out = os.path.join(cfg.results, f"{name}_{r}")
            doc = read_json(out + ".json")
            if doc is None:
                log(f"{out}.json: not found, skipped")
                continue
            files += mod.write(doc, out)
    if "report" in cfg.experiments:
        if read_json(os.path.join(cfg.results, "report.json")) is None:
            log(f"{os.path.join(cfg.results, 'report.json')}: not found, skipped")
        else:
            from lmpc_jax.experiments.present import report

            res = report.write(cfg.results, cfg.robots, log=lambda *a: None)
            files += [*res["figures"], res["readme"]]
    log("wrote " + (", ".join(files) if files else "nothing"))
    return files


def main(argv=None):
    from lmpc_jax import config_cli

    return config_cli.run_main(PresentConfig, run, argv, prog="python -m experiments.present")


if __name__ == "__main__":
    sys.exit(main())
