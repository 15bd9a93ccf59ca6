"""The figure check every saved test figure goes through (tests/conftest.py): it must flag what
a reader would miss and pass a properly drawn chart."""

from __future__ import annotations

import numpy as np

from teachbot.plots import figure_problems, plt


def test_a_labelled_chart_with_legend_has_no_problems() -> None:
    fig, (ax, im) = plt.subplots(1, 2)
    ax.plot([0, 1], [0, 1], label="a")
    ax.plot([0, 1], [1, 0], label="b")
    ax.set_xlabel("env steps")
    ax.set_ylabel("success")
    ax.legend()
    im.imshow(np.zeros((4, 4)))  # an image panel is not a chart
    twin = ax.twinx()  # a twin may leave the shared x label to its sibling
    twin.plot([0, 1], [3, 4], color="k")
    twin.set_ylabel("error [cm]")
    assert figure_problems(fig) == []
    plt.close(fig)


def test_missing_labels_legend_and_shared_colour_are_each_named() -> None:
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1], label="ddpg", color="tab:blue")
    ax.plot([0, 1], [1, 0], label="pets", color="tab:blue")
    problems = figure_problems(fig)
    assert any("no x label" in p for p in problems)
    assert any("no y label" in p for p in problems)
    assert any("no legend" in p for p in problems)
    assert any("'ddpg' and 'pets' share the colour" in p for p in problems)
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    ax.legend()
    assert [p for p in figure_problems(fig) if "share the colour" not in p] == []
    plt.close(fig)


def test_an_axis_turned_off_is_not_a_chart() -> None:
    fig, ax = plt.subplots()
    ax.plot([0, 1], [0, 1])
    ax.axis("off")
    assert figure_problems(fig) == []
    plt.close(fig)


def test_a_colour_bar_needs_only_its_own_label() -> None:
    fig, ax = plt.subplots()
    m = ax.imshow(np.arange(16.0).reshape(4, 4))
    cb = fig.colorbar(m, ax=ax)
    assert any("colour bar without a label" in p for p in figure_problems(fig))
    cb.set_label("latent distance")
    assert figure_problems(fig) == []
    plt.close(fig)
