"""The preview figure of a simulated dataset: example scans of each class, and one run's speeds.

Scans are drawn like the decoder grid (paper Fig. 5a, `svae_lab.figures.scans`): metres, the robot
at the origin heading +y (beam angle 0 points up), ranges clipped at the robot's clip distance.
"""

from __future__ import annotations

from pathlib import Path

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from svae_lab.core.robot import RobotConfig  # noqa: E402
from svae_lab.data.runlog import Dataset  # noqa: E402

N_EXAMPLES = 6
COLOURS = ("tab:green", "tab:red", "tab:purple", "tab:orange", "tab:brown", "tab:pink")


def scan_points(ranges: np.ndarray, robot: RobotConfig) -> tuple[np.ndarray, np.ndarray]:
    """(H,) ranges → plot coordinates with the robot heading +y, clipped at `clip_m`."""
    r = np.minimum(ranges, robot.clip_m)
    angle = robot.beam_angles_rad + np.pi / 2
    return r * np.cos(angle), r * np.sin(angle)


def _examples(dataset: Dataset, class_index: int, rng: np.random.Generator) -> list[tuple]:
    """Up to N_EXAMPLES (run, step) of a class, from as many different runs as possible."""
    found = [(run, np.flatnonzero(run.label == class_index)) for run in dataset.runs]
    found = [(run, steps) for run, steps in found if steps.size]
    rng.shuffle(found)
    picks = [(run, int(rng.choice(steps))) for run, steps in found[:N_EXAMPLES]]
    while found and len(picks) < min(N_EXAMPLES, sum(s.size for _, s in found)):
        run, steps = found[len(picks) % len(found)]
        picks.append((run, int(rng.choice(steps))))
    return picks


def _timeline_run(dataset: Dataset):
    """The run with the most distinct classes (ties: the longest)."""
    return max(dataset.runs, key=lambda run: (len(np.unique(run.label)), run.n_steps))


def write_preview(dataset: Dataset, robot: RobotConfig, path: str | Path, seed: int = 0) -> Path:
    """Write the preview PNG to `path` and return it."""
    rng = np.random.default_rng(seed)
    n_classes = robot.n_classes
    fig = plt.figure(figsize=(2.3 * N_EXAMPLES, 2.3 * n_classes + 2.6))
    grid = fig.add_gridspec(n_classes + 1, N_EXAMPLES, height_ratios=[1] * n_classes + [1.1])
    lim = robot.clip_m + 0.05
    for c, name in enumerate(robot.class_names):
        for j, (run, step) in enumerate(_examples(dataset, c, rng)):
            ax = fig.add_subplot(grid[c, j])
            x, y = scan_points(run.ranges[step], robot)
            ax.scatter(x, y, s=1.5, color="tab:blue")
            ax.plot(0, 0, "^", color="red", markersize=5)
            ax.set(xlim=(-lim, lim), ylim=(-lim, lim), aspect="equal")
            ax.grid(alpha=0.3)
            ax.tick_params(labelsize=6)
            speed = 0.5 * (run.v_left[step] + run.v_right[step])
            ax.set_title(f"{name}\n{run.run_id} t={run.t[step]:.1f}s v={speed:.2f}", fontsize=7)
    run = _timeline_run(dataset)
    ax = fig.add_subplot(grid[n_classes, :])
    ax.plot(run.t, run.v_left, label="v_left", lw=1)
    ax.plot(run.t, run.v_right, label="v_right", lw=1)
    dt = run.t[1] - run.t[0] if run.n_steps > 1 else 1.0
    for c in range(1, n_classes):
        for k in np.flatnonzero(run.label == c):
            ax.axvspan(run.t[k] - dt / 2, run.t[k] + dt / 2, color=COLOURS[c], alpha=0.3, lw=0)
        ax.fill_between([], [], color=COLOURS[c], alpha=0.3, label=robot.class_names[c])
    for t_reset in run.t[run.reset]:
        ax.axvline(t_reset, color="k", ls=":", lw=1)
    ax.set(
        xlabel="t (s)",
        ylabel="wheel speed (m/s)",
        title=f"{run.run_id}: speeds and labels (dotted: operator reset)",
    )
    ax.legend(fontsize=7, ncol=n_classes + 2, loc="upper right")
    fig.suptitle(
        f"{robot.name}, simulated: metres, robot (red) at origin heading +y, ranges clipped at "
        f"{robot.clip_m} m",
        fontsize=10,
    )
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=90)
    plt.close(fig)
    return path
