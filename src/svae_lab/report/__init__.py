"""The report of a sweep: paper Table 1, appendix A and Fig. 4, 5a, 5b from MLflow runs.

    python -m svae_lab.report                                   # the latest sweep of svae_lab
    python -m svae_lab.report --sweep <sweep id> --name paper
    python -m svae_lab.report --group-by model.loss.alpha_factor      # rows per swept param value

Modules: `runs` (the sweep's runs, grouped into rows), `stats` (merged obstacles),
`tables` (Markdown, CSV, LaTeX), `figures` (PNG from the runs' artefacts), `markdown`
(`report.md` section by section), `header`, `appendix_a`, `evaluation`, `robustness` and `paper`
(the report's sections), `build` (`write_report`, which puts them together in `report.md`).

`write_report` and `SweepNotFoundError` are imported on first use, so a module of the report
such as `report.stats` can be imported without loading MLflow or matplotlib.
"""

from typing import Any

__all__ = ["SweepNotFoundError", "write_report"]


def __getattr__(name: str) -> Any:
    if name == "write_report":
        from svae_lab.report.build import write_report

        return write_report
    if name == "SweepNotFoundError":
        from svae_lab.report.runs import SweepNotFoundError

        return SweepNotFoundError
    raise AttributeError(f"module 'svae_lab.report' has no attribute {name!r}")
