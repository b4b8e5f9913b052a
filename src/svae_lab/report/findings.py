"""The paper's headline findings, checked on a sweep's Table 1 beside the paper's own numbers.

    rows = check_findings(ours_table1, ours_confusions)     # [Finding(claim, ours, paper, …)]
    doc.add("## Findings", "", findings_markdown(rows))

Each finding is a claim the paper's Table 1 and appendix A support (§4.3): it is evaluated on the
paper's published means and on the sweep's means over seeds, and the report shows ✓ or ✗ with both
numbers. A claim that needs a method the sweep did not train is left out, not guessed.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Mapping
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from svae_lab.report import figure_files as figures
from svae_lab.report.paper import PAPER_APPENDIX_A, PAPER_CLASSES, PAPER_TABLE1

NORMAL, ROW_COLLISION, UNTRAVERSABLE, TRAVERSABLE, AVERAGE, KAPPA = range(6)
COLUMNS = ["normal", "row collision", "untraversable", "traversable", "average", "kappa"]

Table1 = Mapping[str, np.ndarray]
"""Method → (6,) means: the four classes' accuracy and the average (%), then kappa."""
Confusions = Mapping[str, np.ndarray]
"""Method → (4, 4) mean % of the actual class, columns actual, rows predicted (appendix A)."""


@dataclass(frozen=True)
class Finding:
    claim: str
    ours: bool
    ours_text: str
    paper: bool
    paper_text: str


def _best(column: int, method: str) -> Callable[[Table1, Confusions], tuple[bool, str] | None]:
    def check(table: Table1, _: Confusions) -> tuple[bool, str] | None:
        if method not in table or len(table) < 2:
            return None
        top = max(table, key=lambda m: table[m][column])
        value = table[method][column]
        runner = max((table[m][column], m) for m in table if m != method)
        return (
            top == method,
            f"{method} {_fmt(column, value)}, next {runner[1]} {_fmt(column, runner[0])}",
        )

    return check


def _beats(column: int, better: str, worse: str):
    def check(table: Table1, _: Confusions) -> tuple[bool, str] | None:
        if better not in table or worse not in table:
            return None
        a, b = table[better][column], table[worse][column]
        return a > b, f"{better} {_fmt(column, a)} vs {worse} {_fmt(column, b)}"

    return check


def _lowest(column: int, method: str):
    def check(table: Table1, _: Confusions) -> tuple[bool, str] | None:
        if method not in table or len(table) < 2:
            return None
        low = min(table, key=lambda m: table[m][column])
        others = min((table[m][column], m) for m in table if m != method)
        value = table[method][column]
        return (
            low == method,
            f"{method} {_fmt(column, value)}, next {others[1]} {_fmt(column, others[0])}",
        )

    return check


def _hardest_class(method: str):
    def check(table: Table1, _: Confusions) -> tuple[bool, str] | None:
        if method not in table:
            return None
        classes = table[method][:AVERAGE]
        hardest = int(np.argmin(classes))
        return hardest == UNTRAVERSABLE, f"lowest: {COLUMNS[hardest]} {classes[hardest]:.1f}"

    return check


def _normal_at_least(threshold: float):
    def check(table: Table1, _: Confusions) -> tuple[bool, str] | None:
        worst = min(table, key=lambda m: table[m][NORMAL])
        return bool(table[worst][NORMAL] >= threshold), f"lowest {worst} {table[worst][NORMAL]:.1f}"

    return check


def _kappa_at_least(method: str, threshold: float):
    def check(table: Table1, _: Confusions) -> tuple[bool, str] | None:
        if method not in table:
            return None
        return bool(table[method][KAPPA] >= threshold), f"{method} {table[method][KAPPA]:.3f}"

    return check


def _untraversable_to_row_collision(method: str):
    def check(_: Table1, confusions: Confusions) -> tuple[bool, str] | None:
        if method not in confusions:
            return None
        column = confusions[method][:, UNTRAVERSABLE]  # where its untraversable steps go
        return bool(np.argmax(column) == ROW_COLLISION), (
            f"{column[ROW_COLLISION]:.1f} % to row collision, {column[UNTRAVERSABLE]:.1f} % correct"
        )

    return check


def _fmt(column: int, value: float) -> str:
    return f"{value:.3f}" if column == KAPPA else f"{value:.1f}"


FINDINGS = [
    ("SVAE has the best average accuracy", _best(AVERAGE, "svae")),
    ("SVAE has the best kappa", _best(KAPPA, "svae")),
    ("multi-modal beats uni-modal (svae > svae_uni, average)",
     _beats(AVERAGE, "svae", "svae_uni")),
    ("joint beats two-stage training (svae > vae_mlp, average)",
     _beats(AVERAGE, "svae", "vae_mlp")),
    ("MLP has the lowest average accuracy", _lowest(AVERAGE, "mlp")),
    ("untraversable obstacles are the SVAE's hardest class", _hardest_class("svae")),
    ("normal ≥ 96 % for every method", _normal_at_least(96.0)),
    ("SVAE kappa ≥ 0.75", _kappa_at_least("svae", 0.75)),
    ("PCA+MLR sends most untraversable steps to row collision",
     _untraversable_to_row_collision("pca_mlr")),
]  # fmt: skip


def paper_table1() -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """The paper's Table 1 and appendix-A matrices in the shapes `check_findings` takes."""
    table = {method: np.array(values) for method, (_, values) in PAPER_TABLE1.items()}
    return table, {method: np.array(m) for method, m in PAPER_APPENDIX_A.items()}


def check_findings(table: Table1, confusions: Confusions) -> list[Finding]:
    """Each finding that can be checked on the sweep, on the sweep and on the paper's numbers."""
    paper, paper_confusions = paper_table1()
    rows = []
    for claim, check in FINDINGS:
        ours = check(table, confusions)
        if ours is None:
            continue
        theirs = check(paper, paper_confusions)
        assert theirs is not None, claim  # the paper has every method
        rows.append(Finding(claim, ours[0], ours[1], theirs[0], theirs[1]))
    return rows


def findings_markdown(rows: list[Finding]) -> str:
    lines = ["| finding | this sweep | paper (field data) |", "|---|---|---|"]
    for row in rows:
        ours = f"{'✓' if row.ours else '✗'} {row.ours_text}"
        paper = f"{'✓' if row.paper else '✗'} {row.paper_text}"
        lines.append(f"| {row.claim} | {ours} | {paper} |")
    held = sum(row.ours for row in rows)
    return "\n".join(lines) + f"\n\n{held} of {len(rows)} findings hold on this sweep.\n"


def table1_means(
    rows: list[str], mean: np.ndarray, class_names: list[str]
) -> dict[str, np.ndarray]:
    """Table 1's rows (methods) as `check_findings` takes them; {} unless the paper's classes."""
    if list(class_names) != PAPER_CLASSES:
        return {}
    return {method: mean[i] for i, method in enumerate(rows)}


def add_findings(doc, client, groups, table, class_names: list[str]) -> None:
    """The findings section of a sweep grouped by method (skipped for other classes)."""
    from svae_lab.report.appendix_a import seed_confusions  # appendix A imports the figures

    means = table1_means(table.rows, table.mean, class_names)
    if not means:
        return
    with tempfile.TemporaryDirectory(prefix="svae_lab-findings-") as scratch:
        artifacts = figures.Artifacts(client, Path(scratch))
        confusions = {}
        for group in groups:
            if group.label != "pca_mlr":  # the one claim on a matrix
                continue
            percent = seed_confusions(group, artifacts, class_names)[0]
            if len(percent):
                confusions[group.label] = percent.mean(axis=0)
    doc.add(
        "### Findings of the paper on this sweep",
        "",
        "Each claim of the paper's §4.3, on this sweep's means and on the paper's published "
        "ones (field data); the simulator is not tuned for any of them to hold.",
        "",
        findings_markdown(check_findings(means, confusions)),
    )
