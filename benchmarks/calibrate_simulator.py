"""How hard is the simulated benchmark? Two simple baselines on its run-based test split.

    python benchmarks/calibrate_simulator.py [robot=terrasentia] [simulator=default]

Generates (or reuses) the benchmark, splits it with `split_runs(..., seed=0)` and prints, on the
test runs, the average per-class accuracy (mean recall over classes) and Cohen's kappa of
(a) multinomial logistic regression on the standardised x_l only and
(b) PCA(30) of x_h, with x_l, then logistic regression,
both trained on the train runs with the class weights of the paper's balancing (the
robot config's `balance`: keep × copies, e.g. normal 1/7, untraversable 3×), as the methods
see them. The simulator is calibrated so
that neither exceeds 90 % (DESIGN.md §3); calibrate with these two models only.
"""

from __future__ import annotations

import sys

import numpy as np
from sklearn.decomposition import PCA
from sklearn.linear_model import LogisticRegression
from sklearn.metrics import cohen_kappa_score, confusion_matrix, recall_score
from sklearn.pipeline import make_pipeline
from sklearn.preprocessing import StandardScaler

from svae_lab.data.features import run_features
from svae_lab.data.runlog import read_dataset
from svae_lab.data.splits import split_runs
from svae_lab.robot import load_robot
from svae_lab.simulate.benchmark import ensure_benchmark


def stack(runs, robot, ids):
    chosen = [run for run in runs if run.run_id in set(ids)]
    x_h, x_l = zip(*(run_features(run, robot) for run in chosen), strict=True)
    labels = np.concatenate([run.label for run in chosen]).astype(np.int64)
    keep = labels >= 0
    return np.concatenate(x_h)[keep], np.concatenate(x_l)[keep], labels[keep]


def report(name, model, train, test, class_names) -> None:
    model.fit(*train)
    predicted = model.predict(test[0])
    recall = recall_score(test[1], predicted, average=None, labels=range(len(class_names)))
    kappa = cohen_kappa_score(test[1], predicted)
    per_class = "  ".join(f"{c} {100 * r:.1f}" for c, r in zip(class_names, recall, strict=True))
    print(f"{name}: avg per-class acc {100 * recall.mean():.1f} %, kappa {kappa:.3f}")
    print(f"    per class: {per_class}")
    print("    confusion (rows actual, columns predicted):")
    print(confusion_matrix(test[1], predicted, labels=range(len(class_names))))


def main(argv: list[str]) -> None:
    options = dict(arg.split("=", 1) for arg in argv)
    robot = load_robot(options.get("robot", "terrasentia"))
    root = ensure_benchmark(robot, options.get("simulator", "default"), progress=True)
    dataset = read_dataset(root, robot)
    split = split_runs(dataset.runs, robot.n_classes, seed=0)
    train_h, train_l, train_y = stack(dataset.runs, robot, split.train)
    test_h, test_l, test_y = stack(dataset.runs, robot, split.test)
    print(f"{root.name}: train {len(train_y)} steps, test {len(test_y)} steps")
    print(f"test class counts: {np.bincount(test_y, minlength=robot.n_classes).tolist()}")

    weights = {
        label: robot.balance[name].keep * robot.balance[name].copies if name in robot.balance else 1
        for label, name in enumerate(robot.class_names)
    }

    def logistic():
        return LogisticRegression(class_weight=weights, max_iter=2000)

    report(
        "(a) LR on x_l",
        make_pipeline(StandardScaler(), logistic()),
        (train_l, train_y),
        (test_l, test_y),
        robot.class_names,
    )
    pca = PCA(30, random_state=0).fit(train_h)
    scaler = StandardScaler().fit(train_l)

    def joint(x_h, x_l):
        return np.concatenate([pca.transform(x_h), scaler.transform(x_l)], axis=1)

    report(
        "(b) PCA(30) of x_h + x_l, LR",
        make_pipeline(StandardScaler(), logistic()),
        (joint(train_h, train_l), train_y),
        (joint(test_h, test_l), test_y),
        robot.class_names,
    )


if __name__ == "__main__":
    main(sys.argv[1:])
