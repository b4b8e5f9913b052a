"""Write the site's Table 1 page from a sweep's report, so the page is the report's, not retyped.

    python scripts/results_page.py reports/paper [--out docs/results/table1.md] [--wall "1 h 9 min"]
                                   [--readme README.md]

Takes from `REPORT/report.md` its header table (date, commit, robot, data, runs), the Table 1
section (Table 1, beside the paper, each row's worst seed, the paper's findings on the sweep, the
seeds per row), the cost table and appendix A (figures left out: the site shows its own), and
adds the CPU this machine reports and the sweep's wall time when given. Copies
`REPORT/tables/table1.csv` beside the page for `scripts/docs_figures.py table1`. With `--readme`,
also puts Table 1 with the paper's SVAE row, the stamp and the findings count between the
README's `<!-- table1 begin -->` and `<!-- table1 end -->` lines.
"""

from __future__ import annotations

import argparse
import re
import shutil
import subprocess
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
SECTIONS = ("## Table 1", "## Training time", "## Appendix A")
INTRO = """# Table 1 and appendix A

The paper's protocol (`make reproduce`: 5 methods × 10 weight seeds on the simulated default
benchmark: no validation runs, the last epoch tested; [why](parity.md)) and its report,
`reports/paper/report.md`, beside the paper's field-data figures. This page is written from that
report by `python scripts/results_page.py reports/paper`; the bars are drawn from its
`tables/table1.csv` by `python scripts/docs_figures.py table1`.

![Table 1 as bars: accuracy per class, average, kappa and seed spread](../images/table1.png)

"""


def cpu_name() -> str:
    out = subprocess.run(["lscpu"], capture_output=True, text=True).stdout
    for line in out.splitlines():
        if line.startswith("Model name"):
            return line.split(":", 1)[1].strip()
    return "unknown CPU"


def sections(report: str) -> dict[str, str]:
    """The report's `## ` sections by their first words, image lines left out."""
    parts = re.split(r"(?m)^(?=## )", report)
    found = {}
    for part in parts:
        for head in SECTIONS:
            if part.startswith(head):
                lines = [  # the report's figures and its links to its own files stay there
                    line
                    for line in part.splitlines()
                    if not line.startswith(("![", "Files: ", "Every run of the sweep"))
                ]
                found[head] = "\n".join(lines).strip() + "\n"
    return found


def header_table(report: str) -> str:
    """The report's opening `| key | value |` table."""
    lines = report.splitlines()
    start = next(i for i, line in enumerate(lines) if line.startswith("|"))
    end = next((i for i in range(start, len(lines)) if not lines[i].startswith("|")), len(lines))
    return "\n".join(lines[start:end]) + "\n"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("report", type=Path, help="a report folder (with report.md)")
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "results" / "table1.md")
    parser.add_argument("--wall", help="the sweep's wall time, as measured, for the stamp")
    parser.add_argument("--readme", type=Path, help="also update Table 1 in this README")
    args = parser.parse_args(argv)
    report = (args.report / "report.md").read_text()
    found = sections(report)
    missing = [head for head in SECTIONS if head not in found]
    if missing:
        parser.error(f"{args.report / 'report.md'}: no section {missing[0]!r}")
    stamp = f"Machine: {cpu_name()}, 2 cores, no GPU; PyTorch 2.13.0 (CPU)."
    if args.wall:
        stamp += f" Wall time of `make reproduce`: {args.wall}."
    text = INTRO + "## The sweep\n\n" + header_table(report) + "\n" + stamp + "\n\n"
    text += "\n".join(found[head] for head in SECTIONS)
    args.out.write_text(text)
    shutil.copyfile(args.report / "tables" / "table1.csv", args.out.parent / "table1.csv")
    print(f"wrote {args.out}")
    if args.readme:
        readme_table(args.readme, args.report, report, stamp)
        print(f"updated {args.readme}")


def readme_table(readme: Path, report_dir: Path, report: str, stamp: str) -> None:
    """Table 1 (rounded as the report's Markdown), the paper's SVAE, the sweep's facts."""
    table = (report_dir / "tables" / "table1.md").read_text().split("\n\n", 1)[1]
    rows = [line for line in table.splitlines() if line.startswith("|")]
    facts = dict(re.findall(r"^\| ([^|]+?) \| (.+?) \|$", header_table(report), flags=re.M))
    held = re.search(r"(\d+ of \d+) findings hold", report)
    reported = re.search(r"report (\S+ \S+) UTC", facts.get("date", ""))  # one date: the report's
    lines = [
        "<!-- table1 begin -->",
        f"Git commit {facts.get('git commit', 'unknown')}, {reported.group(1) if reported else ''}"
        f" UTC. {stamp}",
        "",
        *rows,
        "| SVAE, paper (field data) | 98.94 | 82.19 | 58.45 | 88.42 | 82.00 | 0.840 | 10 |",
        "",
        f"Of the paper's headline findings, {held.group(1) if held else 'none checked'} hold on "
        "this sweep ([which](docs/results/table1.md)).",
        "<!-- table1 end -->",
    ]
    text = readme.read_text()
    begin, end = text.index("<!-- table1 begin -->"), text.index("<!-- table1 end -->")
    readme.write_text(text[:begin] + "\n".join(lines) + text[end + len("<!-- table1 end -->") :])


if __name__ == "__main__":
    main()
