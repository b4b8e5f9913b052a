"""Mean ± std tables, each written as Markdown, CSV and LaTeX (booktabs).

    table = results_table(groups, class_names, ddof=1)    # paper Table 1
    paths = write_table(table, out_dir, "table1")           # table1.md, table1.csv, table1.tex

The CSV keeps full precision (a mean and a std column per value column) for other tools; the
Markdown and LaTeX round for reading and mark the best mean of each column in bold.
"""

from __future__ import annotations

import csv
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from svae_lab.evaluation.seeds import mean_std
from svae_lab.report.runs import Group


@dataclass
class Table:
    """Rows × value columns of mean ± std, with optional bold cells and a seed count."""

    title: str
    corner: str  # the header of the row-label column
    columns: list[str]
    rows: list[str]
    mean: np.ndarray  # (R, K)
    std: np.ndarray  # (R, K); NaN where undefined (one seed with ddof=1)
    digits: list[int]  # (K,) decimals shown per column
    bold: np.ndarray | None = None  # (R, K) bool
    n: list[int] | None = None  # (R,) seeds that went into each row
    spanner: str = ""  # a header over the value columns ("actual")

    def cell(self, i: int, j: int) -> tuple[str, bool]:
        """The rounded "mean ± std" of one cell and whether it is bold."""
        if np.isnan(self.mean[i, j]):
            return "—", False
        text = f"{self.mean[i, j]:.{self.digits[j]}f}"
        if not np.isnan(self.std[i, j]):
            text += f" ± {self.std[i, j]:.{self.digits[j]}f}"
        return text, bool(self.bold is not None and self.bold[i, j])


def best_per_column(mean: np.ndarray) -> np.ndarray:
    """(R, K) True where a row has its column's highest mean (every row of a tie)."""
    top = np.where(np.isnan(mean), -np.inf, mean).max(axis=0)
    return np.isclose(mean, top, rtol=0.0, atol=1e-12) & ~np.isnan(mean)


def seed_values(group: Group, class_names: list[str]) -> np.ndarray:
    """(S, C + 2) Table 1's values of each counted seed: accuracy per class and average in %,
    then kappa."""
    keys = [f"test/acc/{name}" for name in class_names] + ["test/avg_acc", "test/kappa"]
    scale = np.array([100.0] * (len(class_names) + 1) + [1.0])
    values = np.array([[run.metrics[key] for key in keys] for run in group.counted])
    return values.reshape(len(group.counted), len(keys)) * scale


def results_table(
    groups: list[Group], class_names: list[str], ddof: int, corner: str = "method"
) -> Table:
    """Paper Table 1: per-class accuracy and average in %, Cohen's kappa, over seeds."""
    mean, std = [], []
    for group in groups:
        m, s = mean_std(seed_values(group, class_names), ddof)
        mean.append(m)
        std.append(s)
    mean, std = np.array(mean), np.array(std)
    return Table(
        title="Classification results: accuracy per actual class and average (%), Cohen's kappa",
        corner=corner,
        columns=[*(name.replace("_", " ") for name in class_names), "average", "kappa"],
        rows=[group.label for group in groups],
        mean=mean,
        std=std,
        digits=[2] * (len(class_names) + 1) + [3],
        bold=best_per_column(mean),
        n=[len(group.counted) for group in groups],
    )


def worst_seed_table(groups: list[Group], class_names: list[str], corner: str = "method") -> Table:
    """Table 1's columns at each row's worst seed (lowest accuracy or kappa), with that seed,
    so that a collapsed seed shows without opening MLflow."""
    n_columns = len(class_names) + 2
    worst = []
    for group in groups:
        values = seed_values(group, class_names)
        worst.append(np.nanmin(values, axis=0) if len(values) else np.full(n_columns, np.nan))
    return Table(
        title="Worst seed of each row: the lowest accuracy per class, average (%) and kappa",
        corner=corner,
        columns=[*(name.replace("_", " ") for name in class_names), "average", "kappa"],
        rows=[group.label for group in groups],
        mean=np.array(worst),
        std=np.full((len(groups), n_columns), np.nan),
        digits=[1] * (len(class_names) + 1) + [3],
        n=[len(group.counted) for group in groups],
    )


COST_METRICS = {
    "time/train_s": "training wall time per run (s)",
    "test/recon_mae_m": "recon MAE (m)",
}


def cost_table(groups: list[Group], ddof: int, corner: str = "method") -> Table:
    """Training time per run and, for generative methods, the test reconstruction error per
    LiDAR point in metres (paper §4.3: 0.388 m); "—" where a method has none."""
    mean, std = [], []
    for group in groups:
        values = np.array(
            [[run.metrics.get(key, np.nan) for key in COST_METRICS] for run in group.counted]
        ).reshape(len(group.counted), len(COST_METRICS))
        m, s = mean_std(values, ddof)
        mean.append(m)
        std.append(s)
    return Table(
        title="Cost and reconstruction",
        corner=corner,
        columns=list(COST_METRICS.values()),
        rows=[group.label for group in groups],
        mean=np.array(mean),
        std=np.array(std),
        digits=[0, 3],
        n=[len(group.counted) for group in groups],
    )


def confusion_table(title: str, percent: np.ndarray, class_names: list[str], ddof: int) -> Table:
    """Mean ± std of (S, C, C) per-seed percentages (columns actual, rows predicted)."""
    mean, std = mean_std(percent, ddof)
    names = [name.replace("_", " ") for name in class_names]
    return Table(
        title=title,
        corner="predicted \\ actual",
        columns=names,
        rows=names,
        mean=mean,
        std=std,
        digits=[2] * len(class_names),
        spanner="actual",
    )


def to_markdown(table: Table) -> str:
    header = [table.corner, *table.columns] + (["n"] if table.n is not None else [])
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for i, row in enumerate(table.rows):
        cells = []
        for j in range(len(table.columns)):
            text, bold = table.cell(i, j)
            cells.append(f"**{text}**" if bold else text)
        if table.n is not None:
            cells.append(str(table.n[i]))
        lines.append("| " + " | ".join([row, *cells]) + " |")
    return "\n".join(lines) + "\n"


def _latex_escape(text: str) -> str:
    for char, escaped in (("\\", r"\textbackslash{}"), ("_", r"\_"), ("&", r"\&"), ("%", r"\%")):
        text = text.replace(char, escaped)
    return text


def to_latex(table: Table) -> str:
    """A booktabs `table` environment; bold cells as `\\mathbf`."""
    k = len(table.columns)
    align = "l" + "c" * k + ("r" if table.n is not None else "")
    header = [_latex_escape(table.corner), *map(_latex_escape, table.columns)]
    header += ["$n$"] if table.n is not None else []
    lines = [
        r"\begin{table}[t]",
        r"  \centering",
        f"  \\caption{{{_latex_escape(table.title)}}}",
        f"  \\begin{{tabular}}{{{align}}}",
        r"    \toprule",
    ]
    if table.spanner:
        lines += [
            f"    & \\multicolumn{{{k}}}{{c}}{{{_latex_escape(table.spanner)}}} \\\\",
            f"    \\cmidrule(lr){{2-{k + 1}}}",
        ]
    lines += ["    " + " & ".join(header) + r" \\", r"    \midrule"]
    for i, row in enumerate(table.rows):
        cells = [_latex_escape(row)]
        for j in range(k):
            text, bold = table.cell(i, j)
            text = text.replace("±", r"\pm").replace("—", "--")
            cells.append(f"$\\mathbf{{{text}}}$" if bold else f"${text}$")
        if table.n is not None:
            cells.append(str(table.n[i]))
        lines.append("    " + " & ".join(cells) + r" \\")
    lines += [r"    \bottomrule", r"  \end{tabular}", r"\end{table}"]
    return "\n".join(lines) + "\n"


def write_csv(table: Table, path: Path) -> None:
    """Full-precision means and stds (empty where undefined); `best` lists the bold columns."""
    with path.open("w", newline="") as handle:
        writer = csv.writer(handle)
        header = [table.corner]
        for column in table.columns:
            header += [f"{column} mean", f"{column} std"]
        header += ["n"] if table.n is not None else []
        header += ["best"] if table.bold is not None else []
        writer.writerow(header)
        for i, row in enumerate(table.rows):
            line = [row]
            for j in range(len(table.columns)):
                for value in (table.mean[i, j], table.std[i, j]):
                    line.append("" if np.isnan(value) else repr(float(value)))
            line += [table.n[i]] if table.n is not None else []
            if table.bold is not None:
                line.append(";".join(c for c, b in zip(table.columns, table.bold[i]) if b))
            writer.writerow(line)


def write_table(table: Table, out_dir: Path, stem: str) -> dict[str, Path]:
    """`<stem>.md`, `<stem>.csv` and `<stem>.tex` in `out_dir`; returns them by suffix."""
    out_dir.mkdir(parents=True, exist_ok=True)
    paths = {suffix: out_dir / f"{stem}.{suffix}" for suffix in ("md", "csv", "tex")}
    paths["md"].write_text(f"**{table.title}**\n\n" + to_markdown(table))
    write_csv(table, paths["csv"])
    paths["tex"].write_text(to_latex(table))
    return paths
