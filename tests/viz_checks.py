"""Checks of what the figures and recordings show, shared by test_viz and test_viz_talos
(imported as ``viz_checks``; pytest puts tests/ on sys.path)."""

from __future__ import annotations

import numpy as np


def drawn_figures(monkeypatch, make, *args, **kwargs) -> list:
    """The matplotlib Figures that ``make(*args, **kwargs)`` saves, laid out as saved."""
    import walkgen.viz.figures as figures

    saved, save = [], figures._save

    def keep(fig, path):
        saved.append(fig)
        return save(fig, path)

    monkeypatch.setattr(figures, "_save", keep)
    make(*args, **kwargs)
    for fig in saved:
        fig.draw_without_rendering()
    return saved


def points_under_legend(ax) -> np.ndarray:
    """(n, 2) data points of ``ax``'s lines that its legend's box covers (display coordinates)."""
    legend = ax.get_legend()
    if legend is None:
        return np.zeros((0, 2))
    box = legend.get_window_extent()
    hidden = []
    for line in ax.lines:
        xy = np.asarray(line.get_xydata(), float).reshape(-1, 2)
        xy = xy[np.all(np.isfinite(xy), axis=1)]
        if not len(xy):
            continue
        px = ax.transData.transform(xy)
        inside = (px[:, 0] >= box.x0) & (px[:, 0] <= box.x1) & (px[:, 1] >= box.y0) & (px[:, 1] <= box.y1)
        hidden.append(xy[inside])
    return np.concatenate(hidden) if hidden else np.zeros((0, 2))


def check_fig5_legends(fig, apex) -> None:
    """No legend of Fig. 5 covers a plotted point, and in particular not the first swing's ``apex``
    ((t, height) in panel (b))."""
    axes = fig.axes
    feet_height = [ax for ax in axes if ax.get_title() == "(b) feet, height"][0]
    box = feet_height.get_legend().get_window_extent()
    x, y = feet_height.transData.transform([apex])[0]
    assert not (box.x0 <= x <= box.x1 and box.y0 <= y <= box.y1), "the legend covers the first swing's apex"
    for ax in axes:
        hidden = points_under_legend(ax)
        assert not len(hidden), f"panel {ax.get_title()!r}: the legend covers {len(hidden)} points, e.g. {hidden[0]}"


def first_apex(table, pose) -> tuple:
    """(t, height) of the first swing foot's highest point."""
    t = table.t
    first = min(("left", "right"), key=lambda s: np.argmax(pose.soles[s][:, 2] > 1e-3))
    z = pose.soles[first][:, 2]
    swing = np.flatnonzero(z > 1e-3)
    end = swing[np.flatnonzero(np.diff(swing) > 1)[0]] if np.any(np.diff(swing) > 1) else swing[-1]
    k = swing[0] + int(np.argmax(z[swing[0]:end + 1]))
    return float(t[k]), float(z[k])


def check_fig7_size(width: int, height: int, with_validation: bool, planar: bool = True) -> None:
    """Fig. 7 in pixels: the nominal height, a width within the fitted bounds."""
    from walkgen.viz.figures import DPI, FIG7_MAX_FACTOR, FIG7_MIN_WIDTH, pixel_size

    nominal_w, nominal_h = pixel_size("fig7", with_validation, planar)
    assert height == nominal_h
    assert round(FIG7_MIN_WIDTH * DPI) <= width <= round(FIG7_MAX_FACTOR * nominal_w), width


def check_fig7_layout(fig) -> None:
    """Fig. 7's panels fill the figure's width (cropped to the walk), and its legend covers
    no panel (so it covers no robot)."""
    fig_box = fig.bbox
    panels = [ax for ax in fig.axes if ax.get_aspect() == 1.0]
    assert panels
    filled = sum(ax.get_window_extent().width for ax in panels) / fig_box.width
    assert filled > 0.7, f"the panels fill only {filled:.0%} of the figure's width"
    [legend] = fig.legends
    box = legend.get_window_extent()
    for ax in panels:
        assert not box.overlaps(ax.get_window_extent()), "the legend lies on a panel"
