"""Small runs in the authors' CSV layout, for the importer's tests."""

from __future__ import annotations

from pathlib import Path

N_RANGES = 1081  # the authors' files carry r_0 … r_1080


def write_authors_run(
    root: Path,
    name: str,
    authors_labels: list[int],
    t0: float = 100.0,
    gap_at: int | None = None,
    lidar_header: str | None = None,
    ranges_mm=None,
) -> tuple[Path, Path]:
    """One run in the authors' layout: LiDAR at 40 Hz in mm, system lines at 5 Hz.

    `ranges_mm` ((n_system, 1081) integers) gives the ranges of the 8 LiDAR lines of each system
    period; by default they count up from 1000 mm, with r_5 = 0 (no return)."""
    (root / "lidar").mkdir(parents=True, exist_ok=True)
    (root / "system").mkdir(parents=True, exist_ok=True)
    n_system = len(authors_labels)
    lidar_lines = [lidar_header] if lidar_header else []
    for j in range(8 * n_system):
        t = t0 + j / 40 + (30.0 if gap_at is not None and j >= 8 * gap_at else 0.0)
        if ranges_mm is None:
            ranges = [1000 + j + k for k in range(N_RANGES)]
            ranges[5] = 0  # no return
        else:
            ranges = ranges_mm[j // 8].tolist()
        lidar_lines.append(",".join([f"{t:.3f}"] + [str(r) for r in ranges]))
    lidar = root / "lidar" / f"{name}.csv"
    lidar.write_text("\n".join(lidar_lines) + "\n")
    system_lines = []
    for i, label in enumerate(authors_labels):
        columns = ["0"] * 45
        columns[40], columns[41] = f"{0.1 * i:.2f}", f"{-0.1 * i:.2f}"
        system_lines.append(",".join(columns + [str(label)]))
    system = root / "system" / f"{name}.csv"
    system.write_text("\n".join(system_lines) + "\n")
    return lidar, system


def edit_line(path: Path, index: int, edit) -> None:
    """Replace line `index` (0-based) of a text file by `edit(line)`."""
    lines = path.read_text().splitlines()
    lines[index] = edit(lines[index])
    path.write_text("\n".join(lines) + "\n")
