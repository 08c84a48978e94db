"""Checks of what the figures and recordings show, shared by the tests of test_viz for every robot
(imported as ``viz_checks``; pytest puts tests/ on sys.path)."""

from __future__ import annotations

import numpy as np


def drawn_figures(monkeypatch, make, *args, **kwargs) -> list:
    """The matplotlib Figures that ``make(*args, **kwargs)`` saves, laid out as saved.

    savefig leaves each figure with the axes positions it drew the PNG with (its layout pass, or
    Fig. 7's own placement); drawing again would lay the figure out anew, which takes as long as
    the save and need not give the saved positions."""
    import walkgen.viz.figures as figures

    saved, save = [], figures._save

    def keep(fig, path):
        saved.append(fig)
        return save(fig, path)

    monkeypatch.setattr(figures, "_save", keep)
    make(*args, **kwargs)
    return saved


def written_and_drawn_figures(out, plan_csv, validation_dir) -> tuple[dict, list]:
    """(name -> PNG path, the Figures as saved) of ``write_figures`` on the plan at ``plan_csv``
    and the validation in ``validation_dir``, written into ``out``: made once, checked both as files
    and as matplotlib figures."""
    import pytest

    from walkgen.planner.plan import read_plan_csv
    from walkgen.viz.figures import write_figures
    from walkgen.viz.trace import read_validation

    made = {}

    def make(*args):
        made.update(write_figures(*args))

    with pytest.MonkeyPatch.context() as mp:
        figs = drawn_figures(mp, make, read_plan_csv(plan_csv), out, read_validation(validation_dir))
    return made, figs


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


def check_fig7_size(width: int, height: int, with_validation: bool, horizontal: tuple = ("x",)) -> None:
    """Fig. 7 in pixels: the nominal height, a width within the fitted bounds."""
    from walkgen.viz.figures import DPI, FIG7_MAX_FACTOR, FIG7_MIN_WIDTH, pixel_size

    nominal_w, nominal_h = pixel_size("fig7", with_validation, horizontal)
    assert height == nominal_h
    assert round(FIG7_MIN_WIDTH * DPI) <= width <= round(FIG7_MAX_FACTOR * nominal_w), width


def check_fig7_layout(fig) -> None:
    """Fig. 7 is cropped to the walk: each equal-aspect panel fills the width it is given, and
    what is drawn spans the figure's width but for thin margins; its legend covers no panel (so
    it covers no robot)."""
    panels = [ax for ax in fig.axes if ax.get_aspect() == 1.0]
    assert panels
    for ax in panels:
        given, used = ax.get_position(original=True).width, ax.get_position().width
        assert used > 0.98 * given, f"{ax.get_title()!r}: the walk fills {used / given:.0%} of its panel's width"
    drawn = fig.get_tightbbox().width  # [in]
    width = fig.get_size_inches()[0]
    assert width - drawn < 0.4, f"{width - drawn:.2f} in of {width:.2f} in are empty margins"
    [legend] = fig.legends
    box = legend.get_window_extent()
    for ax in panels:
        assert not box.overlaps(ax.get_window_extent()), "the legend lies on a panel"


# ---------------------------------------------------------------------- recordings
def read_series(path) -> tuple[dict, dict]:
    """(entity -> values of its Scalars, entity -> its static SeriesLines:colors as RGBA tuples)
    of the recording at ``path``, read back with Rerun's reader."""
    from rerun.chunk import RrdReader

    values, colors = {}, {}
    for chunk in RrdReader(path).store().stream().collect().stream():
        rb = chunk.to_record_batch()
        entity = str(chunk.entity_path)
        if chunk.is_static and "SeriesLines:colors" in rb.schema.names:
            packed = rb.column("SeriesLines:colors")[rb.num_rows - 1].as_py()
            colors[entity] = [tuple(int(c).to_bytes(4, "big")) for c in packed]
        elif not chunk.is_static and "Scalars:scalars" in rb.schema.names:
            rows = [r for r in rb.column("Scalars:scalars").to_pylist() if r]
            values[entity] = np.concatenate([values.get(entity, np.zeros(0)), np.array(rows, float).ravel()])
    return values, colors


def check_torque_colors(colors: dict, legs: dict) -> None:
    """Each joint's torque series has its own colour, and the two legs' differ joint by joint."""
    for side, joints in legs.items():
        mine = [colors[f"/plots/joint_torques/{j}"][0] for j in joints]
        assert len(set(mine)) == len(mine), f"{side} leg: joints share a colour: {dict(zip(joints, mine))}"
    for left, right in zip(legs["left"], legs["right"]):
        assert colors[f"/plots/joint_torques/{left}"] != colors[f"/plots/joint_torques/{right}"], (left, right)


def labelled_ticks(lo: float, hi: float, height: float, spacing: float = 20.0) -> int:
    """How many y labels Rerun's plot draws on [lo, hi] at ``height`` px: it labels multiples of
    powers of ten, a power's labels only when they are more than ``spacing`` px apart."""
    best = 0
    for k in range(-20, 10):
        step = 10.0 ** k
        if height * step / (hi - lo) > spacing:
            n = int(np.floor(hi / step + 1e-9) - np.ceil(lo / step - 1e-9) + 1)
            best = max(best, n)
    return best


def time_series_views(blueprint) -> list:
    """(view, the containers around it, innermost first) for every TimeSeriesView of ``blueprint``."""
    import rerun.blueprint as rrb

    out = []

    def walk(node, parents):
        if isinstance(node, rrb.TimeSeriesView):
            out.append((node, parents))
        for child in getattr(node, "contents", None) or []:
            if not isinstance(child, str):
                walk(child, [node, *parents])

    walk(blueprint.root_container, [])
    return out


def check_plot_views(blueprint, values: dict, height: float) -> None:
    """Every plot has a y range that holds its series and shows at least two labelled ticks at
    ``height`` px, and is as wide as its tab (no plots side by side, which hides the time labels)."""
    import rerun.blueprint as rrb

    views = time_series_views(blueprint)
    assert views
    for view, parents in views:
        name = view.name
        assert not any(isinstance(p, (rrb.Grid, rrb.Horizontal)) for p in parents[:parents.index(
            next(p for p in parents if isinstance(p, rrb.Tabs)))]), f"{name}: side by side with another plot"
        axis = view.properties.get("ScalarAxis")
        assert axis is not None, f"{name}: no y range"
        lo, hi = np.asarray(axis.range.as_arrow_array().to_pylist()[0], float)
        assert labelled_ticks(lo, hi, height) >= 2, f"{name}: [{lo}, {hi}] shows fewer than two y labels"
        origin = str(view.origin).strip("/")
        contents = [view.contents] if isinstance(view.contents, str) else list(view.contents)
        picked = {"/" + c.replace("$origin", origin).strip("/") for c in contents if not c.endswith("/**")}
        inside = [e for e in values if e.startswith(f"/{origin}/") and (not picked or e in picked)]
        assert inside, f"{name}: no series under {origin}"
        for entity in inside:
            v = values[entity][np.isfinite(values[entity])]
            assert lo <= v.min() and v.max() <= hi, f"{name}: {entity} leaves the range [{lo}, {hi}]"


def check_markers_explained(scene, entities, summary: str) -> None:
    """Every entity the 3D view draws (under /world) is one the summary text explains, and the
    centre-of-mass ball is among them."""
    markers = scene.markers()
    for entity in entities:
        if not entity.startswith("/world/"):
            continue
        path = entity[1:]
        explained = [text for paths, text in markers if any(path == p or path.startswith(p + "/") for p in paths)]
        assert explained, f"{entity} is drawn but the summary does not say what it is"
        assert all(text in summary for text in explained), entity
    assert "ball at the height of the centre of mass: the planned centre of mass" in summary


def check_no_legend_covers_data(figs) -> None:
    """No axes legend of any figure covers a point of that axes' lines."""
    for fig in figs:
        for ax in fig.axes:
            hidden = points_under_legend(ax)
            what = fig.get_suptitle() or fig.axes[0].get_title()
            assert not len(hidden), f"{what!r}, axes {ax.get_title() or ax.get_ylabel()!r}: the legend covers " \
                                    f"{len(hidden)} points, e.g. {hidden[0]}"
