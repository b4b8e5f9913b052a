"""`report.md` built section by section, with links relative to the report folder.

doc = Markdown(report_dir)
doc.add("## Table 1", "", to_markdown(table)); doc.image(png, "caption"); doc.files(paths)
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path


@dataclass
class Markdown:
    """report.md, section by section, with links relative to the report folder."""

    root: Path
    parts: list[str] = field(default_factory=list)

    def add(self, *lines: str) -> None:
        self.parts.append("\n".join(lines).rstrip("\n") + "\n")

    def image(self, path: Path, caption: str) -> None:
        self.add(f"![{caption}]({path.relative_to(self.root).as_posix()})")

    def files(self, paths: dict[str, Path]) -> None:
        links = [
            f"[{suffix}]({path.relative_to(self.root).as_posix()})"
            for suffix, path in paths.items()
        ]
        self.add(f"Files: {', '.join(links)}")
