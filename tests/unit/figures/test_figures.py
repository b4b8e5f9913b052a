"""Figures: exact hold-over-resets, scan geometry, and every plot renders small inputs."""

from __future__ import annotations

import io

import matplotlib.pyplot as plt
import numpy as np
import pytest
from matplotlib.figure import Figure
from PIL import Image

from svae_lab.figures import (
    hold_over_resets,
    plot_confusion_matrix,
    plot_latent_grid,
    plot_latent_space,
    plot_reconstructions,
    plot_sensitivity,
    plot_timeline,
    scan_to_xy,
)
from svae_lab.figures import scans as scan_figures

CLASS_NAMES = ["normal", "row_collision", "obstacle"]
N_BEAMS = 64
CLIP_M = 1.8
ANGLES = np.deg2rad(np.linspace(-135.0, 135.0, N_BEAMS))  # (H,)


@pytest.fixture
def scans() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(N, H) scans with some clipped beams, their reconstructions, and (N,) labels."""
    rng = np.random.default_rng(0)
    labels = np.array([0] * 6 + [1] * 4 + [2] * 3)
    x_h = rng.uniform(0.1, 1.0, (labels.size, N_BEAMS))
    x_h[:, :5] = 1.0
    return x_h, np.clip(x_h + 0.05, 0.0, 1.0), labels


def _saves(fig: Figure, tmp_path) -> None:
    path = tmp_path / "figure.png"
    fig.savefig(path, dpi=40)
    assert path.stat().st_size > 0


def test_hold_over_resets_keeps_the_output_from_before_each_reset():
    pred = np.array([3, 0, 1, 2, 2, 0, 1, 1])
    probs = np.eye(4)[pred] * 0.9 + 0.025  # (T, C), one distinct row per class
    reset = np.array([True, False, True, True, False, False, True, False])

    held_pred, held_probs = hold_over_resets(pred, probs, reset)

    # Step 0 has no previous output; steps 2-3 (consecutive resets) keep step 1; step 6 keeps 5.
    np.testing.assert_array_equal(held_pred, [3, 0, 0, 0, 2, 0, 0, 1])
    np.testing.assert_array_equal(held_probs, probs[[0, 1, 1, 1, 4, 5, 5, 7]])
    np.testing.assert_array_equal(pred, [3, 0, 1, 2, 2, 0, 1, 1])  # not in place
    held_pred[0] = 9
    assert pred[0] == 3


def test_hold_over_resets_rejects_mismatched_lengths():
    with pytest.raises(ValueError, match="reset"):
        hold_over_resets(np.zeros(4, int), np.zeros((4, 2)), np.zeros(3, bool))


def test_scan_to_xy_puts_ahead_on_plus_y_and_left_on_minus_x():
    angles = np.array([0.0, np.pi / 2, -np.pi / 2])  # ahead, 90° left, 90° right
    x, y = scan_to_xy(np.array([0.5, 1.0, 0.25]), angles, clip_m=2.0)
    np.testing.assert_allclose(x, [0.0, -2.0, 0.5], atol=1e-12)
    np.testing.assert_allclose(y, [1.0, 0.0, 0.0], atol=1e-12)


def test_scan_to_xy_rejects_a_beam_count_mismatch():
    with pytest.raises(ValueError, match="angles"):
        scan_to_xy(np.zeros((2, 5)), np.zeros(4), 1.8)


def test_confusion_matrix_annotates_every_cell_with_value_and_std(tmp_path):
    matrix = np.array([[90.0, 5.0, 0.0], [6.25, 80.0, 30.0], [3.75, 15.0, 70.0]])
    std = np.full((3, 3), 1.5)
    fig = plot_confusion_matrix(matrix, CLASS_NAMES, title="svae", std=std)

    assert len(fig.axes) == 2  # the matrix and its colour bar
    # Cell (row, column) of each annotation; imshow puts column j at x = j and row i at y = i.
    texts = {
        (round(t.get_position()[1]), round(t.get_position()[0])): t.get_text()
        for t in fig.axes[0].texts
    }
    assert texts[(1, 0)] == "6.25\n±1.50"  # row = predicted, column = actual
    assert texts[(0, 1)] == "5.00\n±1.50"
    assert len(texts) == 9
    _saves(fig, tmp_path)


def test_confusion_matrix_rejects_a_wrong_shape():
    with pytest.raises(ValueError, match=r"expected \(3, 3\)"):
        plot_confusion_matrix(np.zeros((2, 2)), CLASS_NAMES)


def test_reconstructions_show_each_present_class(scans, tmp_path):
    x_h, x_h_hat, labels = scans
    fig = plot_reconstructions(x_h, x_h_hat, labels, CLASS_NAMES, ANGLES, CLIP_M, per_class=2)
    assert len(fig.axes) == 3 * 2
    # Per panel: original hits, original clipped beams (faint), then the reconstruction's.
    clipped = fig.axes[0].collections[1]
    assert len(clipped.get_offsets()) == 5 and clipped.get_alpha() < 0.5
    again = plot_reconstructions(x_h, x_h_hat, labels, CLASS_NAMES, ANGLES, CLIP_M, per_class=2)
    assert [a.get_title() for a in fig.axes] == [a.get_title() for a in again.axes]
    _saves(fig, tmp_path)


def test_latent_space_projects_with_pca_above_two_dimensions(scans, tmp_path):
    _, _, labels = scans
    mu = np.random.default_rng(1).normal(size=(labels.size, 5))
    fig = plot_latent_space(mu, labels, CLASS_NAMES)
    assert len(fig.axes) == 1
    assert "PCA" in fig.axes[0].get_xlabel()
    assert "z1" in plot_latent_space(mu[:, :2], labels, CLASS_NAMES).axes[0].get_xlabel()
    _saves(fig, tmp_path)


def test_latent_grid_titles_follow_z1_columns_and_z2_down_rows(tmp_path):
    seen = []

    def decode(z: np.ndarray) -> np.ndarray:
        seen.append(z)
        return np.full((z.shape[0], N_BEAMS), 0.5)

    fig = plot_latent_grid(decode, ANGLES, CLIP_M, values=np.array([-1.0, 0.0, 1.0]))
    assert len(fig.axes) == 9
    assert seen[0].dtype == np.float32 and seen[0].shape == (9, 2)
    titles = [ax.get_title() for ax in fig.axes]
    assert titles[:3] == ["z=(-1.0, 1.0)", "z=(0.0, 1.0)", "z=(1.0, 1.0)"]
    assert titles[-1] == "z=(1.0, -1.0)"
    _saves(fig, tmp_path)


def _pixels(fig: Figure) -> np.ndarray:
    buffer = io.BytesIO()
    fig.savefig(buffer, format="png", dpi=60, bbox_inches="tight")  # as artifacts.py saves
    return np.asarray(Image.open(io.BytesIO(buffer.getvalue())))


def test_scan_panels_draw_what_shared_axes_drew(scans, monkeypatch):
    """The scan figures' unshared panels with outer labels only (faster to draw) give the same
    pixels as panels sharing x and y, which they replaced."""
    x_h, x_h_hat, labels = scans  # classes of 6, 4 and 3 scans: the last row has an empty panel

    def decode(z: np.ndarray) -> np.ndarray:
        return np.tile(x_h[:1], (z.shape[0], 1))

    def figures() -> list[Figure]:
        return [
            plot_reconstructions(x_h, x_h_hat, labels, CLASS_NAMES, ANGLES, CLIP_M, per_class=4),
            plot_latent_grid(decode, ANGLES, CLIP_M, values=np.array([-1.0, 0.0, 1.0])),
        ]

    new = [_pixels(fig) for fig in figures()]
    monkeypatch.setattr(
        scan_figures, "_scan_panels",
        lambda fig, rows, cols: fig.subplots(rows, cols, squeeze=False, sharex=True, sharey=True),
    )  # fmt: skip
    shared = [_pixels(fig) for fig in figures()]
    for a, b in zip(new, shared):
        assert a.shape == b.shape and np.array_equal(a, b)


def test_latent_grid_rejects_a_decoder_of_the_wrong_width():
    with pytest.raises(ValueError, match="decode returned"):
        plot_latent_grid(lambda z: np.zeros((z.shape[0], 3)), ANGLES, CLIP_M)


def test_timeline_and_sensitivity_render_a_run(tmp_path):
    t = np.arange(20) * 0.2
    y_true = np.array([0] * 8 + [1] * 5 + [-1] * 2 + [2] * 5)
    probs = np.random.default_rng(2).dirichlet(np.ones(3), size=20)  # (T, C)
    y_pred = probs.argmax(axis=1)

    fig = plot_timeline(t, y_true, y_pred, probs, CLASS_NAMES, title="svae")
    assert len(fig.axes) == 2
    _saves(fig, tmp_path)

    fig = plot_sensitivity(t, y_true, {"mlp": y_pred, "svae": np.clip(y_true, 0, 2)}, CLASS_NAMES)
    assert len(fig.axes) == 1
    assert [tick.get_text() for tick in fig.axes[0].get_xticklabels()] == [
        "ground truth",
        "mlp",
        "svae",
    ]
    _saves(fig, tmp_path)


def test_timeline_names_the_bad_label():
    with pytest.raises(ValueError, match=r"y_pred\[1\] = 7"):
        plot_timeline(
            np.arange(3.0), np.zeros(3, int), np.array([0, 7, 0]), np.ones((3, 3)), CLASS_NAMES
        )


def test_no_pyplot_figures_are_left_open(scans):
    x_h, x_h_hat, labels = scans
    plot_reconstructions(x_h, x_h_hat, labels, CLASS_NAMES, ANGLES, CLIP_M)
    plot_confusion_matrix(np.eye(3) * 100, CLASS_NAMES)
    assert plt.get_fignums() == []
