"""The report of a sweep: paper Table 1, appendix A and Fig. 4, 5a, 5b from MLflow runs.

    python -m svae_lab.report                                   # the latest sweep of svae_lab
    python -m svae_lab.report --sweep <sweep id> --name paper
    python -m svae_lab.report --group-by model.loss.alpha_factor      # rows per swept param value

Modules: `runs` (the sweep's runs, grouped into rows), `stats` (mean ± std, merged obstacles),
`tables` (Markdown, CSV, LaTeX), `figures` (PNG from the runs' artefacts), `markdown`
(`report.md` section by section), `header`, `appendix_a`, `evaluation`, `robustness` and `paper`
(the report's sections), `build` (`write_report`, which puts them together in `report.md`).
"""

from svae_lab.report.build import write_report
from svae_lab.report.runs import SweepNotFoundError

__all__ = ["SweepNotFoundError", "write_report"]
