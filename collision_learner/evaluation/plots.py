"""PNG figures of an experiment: the paper's Fig. 3, the test-set metrics per iteration, and the map."""

import matplotlib

matplotlib.use("Agg")  # files only; no display is needed or assumed
import matplotlib.pyplot as plt  # noqa: E402
from matplotlib.patches import Rectangle  # noqa: E402
from matplotlib.ticker import MaxNLocator  # noqa: E402

from uav_grid_sim.grid import GridMap  # noqa: E402
from uav_grid_sim.motion import HEADING_VECTORS, SPEEDS  # noqa: E402

SPEED_COLOURS = {1: "tab:green", 2: "tab:orange", 3: "tab:red"}


def plot_movements(trials: list, path) -> None:
    """Fig. 3: cumulative movements against the number of collisions learnt, one line per trial."""
    figure, axes = plt.subplots(figsize=(7, 4.5))
    for trial in trials:
        records = trial["collisions"]
        axes.plot([r["collision"] for r in records], [r["moves"] for r in records], label=f"trial {trial['trial']}")
    axes.set_xlabel("collisions learnt")
    axes.set_ylabel("cumulative movements")
    axes.set_title("Movements required before experiencing each collision (paper's Fig. 3)")
    axes.grid(alpha=0.3)
    axes.legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def plot_metrics(trials: list, path) -> None:
    """PPV, TPR, ACC and the misclassified count on the all-events test set after every collision,
    placed at collision / 3 so the x axis reads in iterations."""
    figure, panels = plt.subplots(2, 2, figsize=(10, 7), sharex=True)
    titles = (("precision", "precision (PPV)"), ("recall", "recall (TPR)"), ("accuracy", "accuracy (ACC)"),
              ("misclassified", "misclassified test events"))
    for axes, (metric, title) in zip(panels.flat, titles):
        for trial in trials:
            records = trial["collisions"]
            axes.plot([r["collision"] / len(SPEEDS) for r in records], [r["metrics"][metric] for r in records],
                      label=f"trial {trial['trial']}")
        axes.set_title(title)
        axes.grid(alpha=0.3)
        axes.xaxis.set_major_locator(MaxNLocator(integer=True))
        if metric == "misclassified":
            axes.set_yscale("symlog", linthresh=1)
            axes.set_ylim(bottom=0)
        elif metric == "accuracy":
            axes.set_ylim(0.88, 1.002)   # "predict all safe" already scores 0.90 on the test set
        else:
            axes.set_ylim(0, 1.02)
    for axes in panels[1]:
        axes.set_xlabel("iteration (one collision learnt at each speed)")
    panels[0, 0].legend()
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)


def plot_map(grid: GridMap, path, collisions=()) -> None:
    """The map (obstacles black), the start pose, and where the given collision records happened."""
    figure, axes = plt.subplots(figsize=(6, 6))
    axes.add_patch(Rectangle((0, 0), grid.width, grid.height, fill=False, linewidth=2))
    for y in range(grid.height):
        for x in range(grid.width):
            if grid.blocked[y, x]:
                axes.add_patch(Rectangle((x, y), 1, 1, color="black"))
    for record in collisions:
        x, y, heading = record["pose"]
        dx, dy = HEADING_VECTORS[heading]
        axes.plot(x + 0.5 + 0.25 * dx, y + 0.5 + 0.25 * dy, "x", color=SPEED_COLOURS.get(record["speed"], "grey"))
    start = grid.start
    dx, dy = HEADING_VECTORS[start.heading]
    axes.arrow(start.x + 0.5 - 0.3 * dx, start.y + 0.5 - 0.3 * dy, 0.4 * dx, 0.4 * dy, width=0.25,
               color="tab:blue", length_includes_head=True)
    for mover in grid.movers:       # where each starts, a patrol's segment drawn
        cells = mover.path()
        axes.plot([x + 0.5 for x, _ in cells], [y + 0.5 for _, y in cells], "-", color="tab:purple", alpha=0.5)
        axes.plot(mover.x + 0.5, mover.y + 0.5, "o", color="tab:purple", markersize=7)
    if grid.movers:
        axes.plot([], [], "o", color="tab:purple", label="mover (where it starts)")
    for speed, colour in SPEED_COLOURS.items():
        axes.plot([], [], "x", color=colour, label=f"collision at speed {speed}")
    if collisions:
        axes.legend(loc="upper center", bbox_to_anchor=(0.5, -0.04), ncol=3, fontsize=8)
    axes.set_xlim(0, grid.width)
    axes.set_ylim(0, grid.height)
    axes.set_aspect("equal")
    axes.set_xticks(range(0, grid.width + 1, 5))
    axes.set_yticks(range(0, grid.height + 1, 5))
    axes.set_title(f"{grid.width} x {grid.height} map, start (blue) and collisions of trial 1")
    figure.tight_layout()
    figure.savefig(path, dpi=120)
    plt.close(figure)
