"""Calibrate the field simulator: the physics per class, and two linear probes against the paper.

    python benchmarks/calibrate_simulator.py [robot=terrasentia] [simulator=default]
                                             [sector_features=mean|authors_flags]

The calibration protocol (docs/simulator.md#calibration-protocol): the simulator is tuned only with
what this script prints and the physics tests (tests/unit/simulate/test_simulate.py), never with the
learned methods, which are its test. It generates (or reuses) the benchmark, splits it by run as
training does (`split_runs(..., seed=0)`), and prints

1. the physics per class, as the sensors show it: how close the nearest return ahead is, how
   often the four front sectors are all (or any) within 25 cm (the authors' clearance test), how
   tilted the corridor is, what the wheels do (share at cruise speed, share stopped);
2. (a) logistic regression on the standardised x_l alone, and (b) PCA(30) of x_h with x_l, then
   logistic regression (the paper's PCA+MLR), both trained on the train runs with the class
   weights of the paper's balancing (the robot config's `balance`, keep × copies), and (b)'s
   confusion matrix on the test runs beside the paper's PCA+MLR matrix (appendix A; columns
   actual, rows predicted, % of actual);
3. for a robot with the paper's four classes, the targets for (b) and whether they are met
   (the exit status is 1 if one is not). The targets follow from the field data: normal driving
   is easy to tell from every anomaly; the hard part, for a linear model, is telling an
   untraversable obstacle from a row collision, since close plants at the front look alike
   locally and only the corridor's global shape tells them apart (paper §4.3).

The default test split holds only a handful of untraversable episodes, so one split's figures
move by tens of points with the split and with any physics change that redraws the episodes.
`spread=SxK` judges a physics change on more than that: it simulates the benchmark with
simulator seeds 0 … S-1 (in memory, not cached) and prints probe (b)'s per-class accuracy over
those S benchmarks × split seeds 0 … K-1 (mean, standard deviation, range), and the targets
checked on the mean matrix:

    python benchmarks/calibrate_simulator.py spread=4x3     # 12 probes
"""

from __future__ import annotations

import sys
from dataclasses import replace

import numpy as np
from sklearn.decomposition import PCA
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import confusion_matrix
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler
from tqdm import tqdm

from svae_lab.core.feature_layout import SECTOR_FEATURES
from svae_lab.core.robot import load_robot
from svae_lab.core.scores import scores
from svae_lab.data.features import authors_clearance_flags, run_features
from svae_lab.data.runlog import read_dataset
from svae_lab.data.splits import split_runs
from svae_lab.evaluation.confusion import percent_predicted_by_actual
from svae_lab.simulate.benchmark import ensure_benchmark, generate_runs
from svae_lab.simulate.motion import encoder_quantum
from svae_lab.simulate.simulator_config import load_simulator

PAPER_CLASSES = ["normal", "row_collision", "untraversable_obstacle", "traversable_obstacle"]
# Paper, appendix A, "Confusion matrix for PCA+MLR": rows predicted, columns actual, % of actual.
PAPER_PCA_MLR = np.array(
    [
        [97.87, 0.00, 1.11, 0.00],
        [1.50, 78.08, 81.11, 3.16],
        [0.25, 2.74, 2.22, 0.00],
        [0.37, 19.18, 15.56, 96.84],
    ]
)
SHORT = {"normal": "normal", "row_collision": "row coll.", "untraversable_obstacle": "untrav."}
SHORT["traversable_obstacle"] = "trav."


def stack(runs, robot, ids, sector_features):
    chosen = [run for run in runs if run.run_id in set(ids)]
    parts = [run_features(run, robot, sector_features) for run in chosen]
    x_h, x_l = zip(*parts, strict=True)
    labels = np.concatenate([run.label for run in chosen]).astype(np.int64)
    keep = labels >= 0
    return np.concatenate(x_h)[keep], np.concatenate(x_l)[keep], labels[keep]


def physics(runs, robot) -> None:
    """Per class: where the robot stands and what the front sectors and wheels read."""
    ranges = np.concatenate([run.ranges for run in runs])
    labels = np.concatenate([run.label for run in runs])
    speed = np.concatenate([0.5 * (run.v_left + run.v_right) for run in runs])
    flags = authors_clearance_flags(ranges, robot)
    angle = np.rad2deg(robot.beam_angles_rad)
    clipped = np.minimum(ranges, robot.clip_m)
    ahead = clipped[:, np.abs(angle) <= 30].min(axis=1)
    left = np.percentile(clipped[:, (angle > 30) & (angle < 120)], 10, axis=1)
    right = np.percentile(clipped[:, (angle < -30) & (angle > -120)], 10, axis=1)
    tilt = np.abs(np.log(np.maximum(left, 0.01) / np.maximum(right, 0.01)))
    cruise, stopped = 0.7 * robot.body.cruise_speed_mps, 0.5 * encoder_quantum(robot)
    print("physics per class (all runs): nearest return within ±30° (median, m); front sectors")
    print("within 25 cm (authors' flags 0): all four / any; corridor asymmetry |ln(left/right)|;")
    print(f"mean wheel speed: share >= 70 % of cruise ({cruise:.2f} m/s), share stopped")
    print(f"  {'class':24s} {'steps':>6s} {'%':>5s} {'ahead':>6s} {'all4':>5s} {'any':>5s}"
          f" {'asym':>5s} {'cruise':>7s} {'stop':>5s}")  # fmt: skip
    for c, name in enumerate(robot.class_names):
        m = labels == c
        if not m.any():
            continue
        blocked = flags[m] == 0
        print(
            f"  {name:24s} {int(m.sum()):6d} {100 * m.mean():5.1f} {np.median(ahead[m]):6.2f}"
            f" {100 * blocked.all(axis=1).mean():4.0f}% {100 * blocked.any(axis=1).mean():4.0f}%"
            f" {np.median(tilt[m]):5.2f} {100 * (speed[m] >= cruise).mean():6.0f}%"
            f" {100 * (np.abs(speed[m]) < stopped).mean():4.0f}%"
        )


def percent_of_actual(actual: np.ndarray, predicted: np.ndarray, n_classes: int) -> np.ndarray:
    """The confusion matrix in % of actual, rows actual (the report's matrix, transposed)."""
    counts = confusion_matrix(actual, predicted, labels=range(n_classes))
    return percent_predicted_by_actual(counts).T


def score(name: str, actual: np.ndarray, predicted: np.ndarray, class_names) -> np.ndarray:
    """Print the headline scores (the platform's own, `svae_lab.core.scores.scores`);
    returns the confusion matrix, % of actual (rows actual)."""
    result = scores(confusion_matrix(actual, predicted, labels=range(len(class_names))))
    recall = 100 * result["recall"]
    per_class = "  ".join(f"{SHORT.get(c, c)} {r:.1f}" for c, r in zip(class_names, recall))
    print(f"{name}: avg per-class acc {100 * result['avg_acc']:.1f} %, kappa {result['kappa']:.3f}")
    print(f"    per class: {per_class}")
    return percent_of_actual(actual, predicted, len(class_names))


def print_beside_paper(percent: np.ndarray, class_names: list[str]) -> None:
    """Ours beside the paper's PCA+MLR matrix, in the paper's layout (columns actual)."""
    ours = percent.T  # rows predicted, columns actual
    paper = PAPER_PCA_MLR if class_names == PAPER_CLASSES else None
    head = "".join(f"{SHORT.get(c, c)[:9]:>10s}" for c in class_names)
    print("(b) confusion, % of actual: columns actual, rows predicted")
    print(f"  {'predicted':11s}{head}   |  paper (field data, appendix A)" if paper is not None
          else f"  {'predicted':11s}{head}")  # fmt: skip
    for r, name in enumerate(class_names):
        row = "".join(f"{v:10.1f}" for v in ours[r])
        side = "   | " + "".join(f"{v:9.2f}" for v in paper[r]) if paper is not None else ""
        print(f"  {SHORT.get(name, name)[:11]:11s}{row}{side}")


def targets(percent: np.ndarray) -> list[tuple[str, bool]]:
    """The calibration targets for probe (b) (docs/simulator.md), from its matrix (rows actual,
    %)."""
    normal, row, untrav, trav = range(4)
    untrav_errors = np.delete(percent[untrav], untrav)
    return [
        (f"normal >= 96 % ({percent[normal, normal]:.1f})", percent[normal, normal] >= 96),
        (f"traversable >= 85 % ({percent[trav, trav]:.1f})", percent[trav, trav] >= 85),
        (f"row collision 65-90 % ({percent[row, row]:.1f})", 65 <= percent[row, row] <= 90),
        (f"untraversable <= 40 % ({percent[untrav, untrav]:.1f})", percent[untrav, untrav] <= 40),
        (
            f"most untraversable errors go to row collision ({percent[untrav, row]:.1f} of"
            f" {untrav_errors.sum():.1f})",
            percent[untrav, row] > 0.5 * untrav_errors.sum(),
        ),
        (
            "no anomaly class > 10 % predicted normal ("
            + ", ".join(f"{percent[c, normal]:.1f}" for c in (row, untrav, trav))
            + ")",
            bool((percent[1:, normal] <= 10).all()),
        ),
    ]


def logistic(robot) -> LogisticRegression:
    """Logistic regression with the class weights of the paper's balancing (keep × copies)."""
    weights = {
        label: robot.balance[name].keep * robot.balance[name].copies if name in robot.balance else 1
        for label, name in enumerate(robot.class_names)
    }
    return LogisticRegression(class_weight=weights, max_iter=2000)


def split_steps(runs, robot, split_seed, sector_features):
    """One run split's labelled steps: (x_h, x_l, y) of its training runs and of its test runs."""
    split = split_runs(runs, robot.n_classes, seed=split_seed)
    return tuple(stack(runs, robot, ids, sector_features) for ids in (split.train, split.test))


def fit_pca_mlr(robot, train_h, train_l, train_y):
    """Probe (b), the paper's PCA+MLR: PCA(30) of x_h beside the standardised x_l, then logistic
    regression; returns its prediction for (x_h, x_l)."""
    pca = PCA(30, random_state=0).fit(train_h)
    scaler = StandardScaler().fit(train_l)

    def joint(x_h, x_l):
        return np.concatenate([pca.transform(x_h), scaler.transform(x_l)], axis=1)

    model = make_pipeline(StandardScaler(), logistic(robot)).fit(joint(train_h, train_l), train_y)
    return lambda x_h, x_l: model.predict(joint(x_h, x_l))


def probes(runs, robot, split_seed, sector_features) -> np.ndarray:
    """Print one split's sizes, the physics per class and probes (a) and (b), fitted on its
    training runs; returns (b)'s confusion matrix on its test runs (% of actual, rows actual)."""
    (train_h, train_l, train_y), (test_h, test_l, test_y) = split_steps(
        runs, robot, split_seed, sector_features
    )
    print(f"train {len(train_y)}, test {len(test_y)} steps; x_l {sector_features}")
    print(f"test class counts: {np.bincount(test_y, minlength=robot.n_classes).tolist()}")
    physics(runs, robot)
    x_l_only = make_pipeline(StandardScaler(), logistic(robot)).fit(train_l, train_y)
    score("(a) LR on x_l", test_y, x_l_only.predict(test_l), robot.class_names)
    predict = fit_pca_mlr(robot, train_h, train_l, train_y)
    predicted = predict(test_h, test_l)
    return score("(b) PCA(30) of x_h + x_l, LR", test_y, predicted, robot.class_names)


def pca_mlr_matrix(runs, robot, split_seed, sector_features) -> np.ndarray:
    """Probe (b) alone, printing nothing: its confusion matrix on one split's test runs (% of
    actual, rows actual)."""
    train, (test_h, test_l, test_y) = split_steps(runs, robot, split_seed, sector_features)
    predict = fit_pca_mlr(robot, *train)
    return percent_of_actual(test_y, predict(test_h, test_l), robot.n_classes)


def spread(robot, simulator, text: str, sector_features: str) -> np.ndarray:
    """Probe (b) over simulator seeds × split seeds (`text` "SxK"); prints the per-class spread,
    returns the mean confusion matrix (rows actual)."""
    try:
        n_seeds, n_splits = (int(n) for n in text.lower().split("x"))
    except ValueError:
        raise SystemExit(f"spread: SxK with two integers, e.g. 4x3, got {text!r}") from None
    if n_seeds < 1 or n_splits < 1:
        raise SystemExit(f"spread: S and K must be >= 1, got {text!r}")
    base = load_simulator(simulator)
    matrices = []
    for seed in tqdm(range(n_seeds), desc="simulator seeds", unit="benchmark"):
        runs = generate_runs(robot, replace(base, seed=seed))
        matrices += [pca_mlr_matrix(runs, robot, k, sector_features) for k in range(n_splits)]
    recall = np.array([np.diag(m) for m in matrices])
    print(f"(b) per-class accuracy over simulator seeds 0-{n_seeds - 1} x split seeds "
          f"0-{n_splits - 1} ({len(matrices)} probes): mean ± sd [min, max]")  # fmt: skip
    for c, name in enumerate(robot.class_names):
        column = recall[:, c]
        sd = column.std(ddof=1) if len(column) > 1 else 0.0
        print(f"  {SHORT.get(name, name):10s} {column.mean():5.1f} ± {sd:4.1f}"
              f"  [{column.min():5.1f}, {column.max():5.1f}]")  # fmt: skip
    return np.mean(matrices, axis=0)


def main(argv: list[str]) -> int:
    options = dict(arg.split("=", 1) for arg in argv)
    robot = load_robot(options.get("robot", "terrasentia"))
    simulator = options.get("simulator", "default")
    sector_features = options.get("sector_features", "mean")
    if sector_features not in SECTOR_FEATURES:
        raise SystemExit(f"sector_features: one of {SECTOR_FEATURES}, got {sector_features!r}")
    if "spread" in options:
        percent = spread(robot, simulator, options["spread"], sector_features)
    else:
        root = ensure_benchmark(robot, simulator, progress=True)
        print(f"{root.name}, split seed 0:", end=" ")
        percent = probes(read_dataset(root, robot).runs, robot, 0, sector_features)
    print_beside_paper(percent, robot.class_names)
    if robot.class_names != PAPER_CLASSES:
        return 0
    results = targets(percent)
    print("targets for (b)" + (" on the mean matrix:" if "spread" in options else ":"))
    for text, met in results:
        print(f"  [{'met' if met else 'MISSED'}] {text}")
    return 0 if all(met for _, met in results) else 1


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
