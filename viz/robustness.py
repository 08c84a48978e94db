"""The robustness figure of a sweep (``DIR/robustness.png``), drawn from its summary
(``robustness.json``, :func:`walkgen.validation.sweep.robustness`)."""

from __future__ import annotations

import os

import numpy as np

from walkgen.atomic import atomic_path
from walkgen.validation.sweep import REPLANNED, STABILIZED, display_name


def plot_robustness(summary: dict, path: str | os.PathLike) -> None:
    """robustness.png: the largest push survived per direction and phase, and the pass rate per
    class, the plans side by side, each plan's stabilized replays (hatched) beside its open-loop ones."""
    # lazy: matplotlib is loaded only by the code that needs it
    import matplotlib

    matplotlib.use("Agg")
    # lazy: matplotlib is loaded only by the code that needs it
    import matplotlib.pyplot as plt
    plans = summary["plans"]
    labels = list(plans)
    cases = sorted({(d, ph) for p in plans.values() for d, phases in p["largest_push"].items() for ph in phases})
    classes = sorted({c for p in plans.values() for c in p["pass_rate"]})
    fig, axes = plt.subplots(1, 2, figsize=(12, 4.5),
                             gridspec_kw={"width_ratios": [max(len(cases), 1), max(len(classes), 1)]})
    width = 0.8 / max(len(labels), 1)

    def base(label):  # the plan's label without its controller's suffixes (stabilizer, replanning, sensors)
        return label.partition(STABILIZED)[0]

    bases = list(dict.fromkeys(base(label) for label in labels))
    colours = plt.rcParams["axes.prop_cycle"].by_key()["color"]

    def style(label):  # a plan's colour; hatched when stabilized (cross-hatched when replanning too)
        on = STABILIZED in label
        colour = colours[bases.index(base(label)) % len(colours)]
        hatch = "xx" if REPLANNED in label else "//" if on else None
        return {"color": colour, "alpha": 1.0 if on else 0.55, "hatch": hatch,
                "edgecolor": "black" if on else colour, "linewidth": 0.5}

    ax = axes[0]
    for i, label in enumerate(labels):
        lp = plans[label]["largest_push"]
        values = [(lp.get(d, {}).get(ph, {}).get("largest_survived_Ns") or 0.0) for d, ph in cases]
        ax.bar(np.arange(len(cases)) + (i - (len(labels) - 1) / 2) * width, values, width,
               label=display_name(label), **style(label))
    ticks = [f"{d}\n" + ph.replace("_support", "\nsupport").replace("_", " ").replace(", ", "\n") for d, ph in cases]
    ax.set_xticks(range(len(cases)), ticks, fontsize=7)
    ax.set_ylabel("largest push survived [N s]\n(below the first fall on the grid)")
    ax.set_title("pushes on the trunk")
    handles, names = ax.get_legend_handles_labels()
    ax = axes[1]
    for i, label in enumerate(labels):
        pr = plans[label]["pass_rate"]
        values = [pr[c]["pass_rate"] if c in pr else 0.0 for c in classes]
        ax.bar(np.arange(len(classes)) + (i - (len(labels) - 1) / 2) * width, values, width, label=label,
               **style(label))
    ax.set_xticks(range(len(classes)), [c.replace("_", "\n") for c in classes], fontsize=8)
    ax.set_ylim(0, 1.05)
    ax.set_ylabel("pass rate (did not fall)")
    ax.set_title("per perturbation class")
    rows = -(-len(labels) // 3)
    fig.legend(handles, names, loc="lower center", ncol=min(len(labels), 3), fontsize=8)  # below the axes
    fig.tight_layout(rect=(0, 0.06 * rows + 0.02, 1, 1))

    with atomic_path(path) as tmp:
        fig.savefig(tmp, dpi=110, format="png")
    plt.close(fig)
