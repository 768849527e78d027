"""Draws docs/node_graph.svg, the stack's node graph, from the interface table (uav_collision_common.interface),
so the picture cannot drift from the code: test/test_layout.py fails when the committed file differs.

Run: .venv/bin/python scripts/node_graph.py [--out docs/node_graph.svg]
"""

import argparse
import math
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from uav_collision_common.interface import SERVICES, TOPICS, WATCHERS  # noqa: E402

WIDTH, HEIGHT = 960, 620
# Where each node sits: the learning loop across the top half, the watchers below it, the safety filter and
# a person's teleop on the right.
NODE_PLACES = {"grid_sim": (130, 250), "learner": (480, 90), "random_walk": (830, 250),
               "rerun_viz": (330, 540), "record": (570, 540), "stack": (830, 60),
               "safety_filter": (830, 420), "teleop_key": (830, 560)}
# Where the boxes that link a node to nobody in the stack (its /clock, a service only users call) sit.
LONELY = {"grid_sim": (0, -150), "learner": (-190, -45), "safety_filter": (-150, -95)}
EVERY_NODE = {"/diagnostics"}      # drawn as a box of its own: an arrow from each node would hide the rest
NODE_SIZE, TOPIC_SIZE = (130, 40), (150, 24)
SPREAD = 30                   # pixels between topics that link the same two nodes
COLOURS = {"node": "#dbe8f7", "edge": "#333333", "watch": "#9aa5b1", "service": "#7a4fa0"}


def anchor(item) -> tuple:
    """The two nodes a box sits between: a topic's publisher and the first subscriber that acts on it, a
    service's server and its last client (its first is often a topic's too)."""
    if hasattr(item, "publishers"):
        actors = [name for name in item.subscribers if name not in WATCHERS] or list(item.subscribers)
        return (item.publishers[0], *actors[:1])
    return item.servers[0], (item.clients or item.servers)[-1]


def box_places() -> dict:
    """Each topic and service at the midpoint of its two nodes, stacked where several share them."""
    groups = {}
    for item in (*TOPICS.values(), *SERVICES.values()):
        groups.setdefault(frozenset(anchor(item)), []).append(item)
    places = {}
    for pair, items in groups.items():
        ends = [NODE_PLACES[name] for name in sorted(pair)]
        if len(ends) == 1:
            offset = LONELY[next(iter(pair))]
            middle = (ends[0][0] + offset[0], ends[0][1] + offset[1])
        else:
            middle = ((ends[0][0] + ends[1][0]) / 2, (ends[0][1] + ends[1][1]) / 2)
        for k, item in enumerate(items):
            places[item.name] = (middle[0], middle[1] + (k - (len(items) - 1) / 2) * SPREAD)
    return places


def clip(centre: tuple, size: tuple, towards: tuple) -> tuple:
    """Where the line from the centre of a box towards a point leaves the box."""
    dx, dy = towards[0] - centre[0], towards[1] - centre[1]
    scale = min((size[0] / 2) / abs(dx) if dx else math.inf, (size[1] / 2) / abs(dy) if dy else math.inf)
    return round(centre[0] + dx * scale, 1), round(centre[1] + dy * scale, 1)


def line(start, start_size, end, end_size, colour: str, dashed: bool = False) -> str:
    (x1, y1), (x2, y2) = clip(start, start_size, end), clip(end, end_size, start)
    dash = ' stroke-dasharray="5,3"' if dashed else ""
    return (f'<line x1="{x1}" y1="{y1}" x2="{x2}" y2="{y2}" stroke="{colour}" stroke-width="1.4"{dash} '
            f'marker-end="url(#arrow-{colour[1:]})"/>')


def box(centre, size, text: str, fill: str, stroke: str, dashed: bool = False, bold: bool = False) -> str:
    x, y = centre[0] - size[0] / 2, centre[1] - size[1] / 2
    dash = ' stroke-dasharray="4,2"' if dashed else ""
    weight = ' font-weight="bold"' if bold else ""
    return (f'<rect x="{x}" y="{y}" width="{size[0]}" height="{size[1]}" rx="6" fill="{fill}" stroke="{stroke}"'
            f'{dash}/>\n<text x="{centre[0]}" y="{centre[1] + 4.5}" text-anchor="middle"{weight}>{text}</text>')


def edges(places: dict) -> list:
    """Publisher -> topic -> subscriber arrows (grey to a watcher), client -> service -> server dashed ones."""
    drawn = []
    for topic in (topic for topic in TOPICS.values() if topic.name not in EVERY_NODE):
        here = places[topic.name]
        drawn += [line(NODE_PLACES[publisher], NODE_SIZE, here, TOPIC_SIZE, COLOURS["edge"])
                  for publisher in topic.publishers]
        drawn += [line(here, TOPIC_SIZE, NODE_PLACES[subscriber], NODE_SIZE,
                       COLOURS["watch"] if subscriber in WATCHERS else COLOURS["edge"])
                  for subscriber in topic.subscribers]
    for service in SERVICES.values():
        here = places[service.name]
        drawn += [line(NODE_PLACES[caller], NODE_SIZE, here, TOPIC_SIZE, COLOURS["service"], dashed=True)
                  for caller in service.clients]
        drawn += [line(here, TOPIC_SIZE, NODE_PLACES[server], NODE_SIZE, COLOURS["service"], dashed=True)
                  for server in service.servers]
    return drawn


def svg() -> str:
    places = box_places()
    parts = [f'<svg xmlns="http://www.w3.org/2000/svg" width="{WIDTH}" height="{HEIGHT}" '
             f'viewBox="0 0 {WIDTH} {HEIGHT}" font-family="DejaVu Sans, Arial, sans-serif" font-size="13">',
             '<defs>']
    for colour in sorted(set(COLOURS.values())):
        parts.append(f'<marker id="arrow-{colour[1:]}" viewBox="0 0 10 10" refX="10" refY="5" markerWidth="7" '
                     f'markerHeight="7" orient="auto-start-reverse"><path d="M 0 0 L 10 5 L 0 10 z" '
                     f'fill="{colour}"/></marker>')
    parts += ['</defs>', f'<rect width="{WIDTH}" height="{HEIGHT}" fill="white"/>']
    parts += edges(places)
    for topic in TOPICS.values():
        label = f"{topic.name} (every node)" if topic.name in EVERY_NODE else topic.name
        parts.append(box(places[topic.name], TOPIC_SIZE, label, "white", COLOURS["edge"]))
    for service in SERVICES.values():
        parts.append(box(places[service.name], TOPIC_SIZE, f"{service.name} (srv)", "#f4eefa", COLOURS["service"],
                         dashed=True))
    for name, centre in NODE_PLACES.items():
        parts.append(box(centre, NODE_SIZE, name, COLOURS["node"], "#2f5d8a", bold=True))
    parts.append(f'<text x="12" y="{HEIGHT - 12}" font-size="11" fill="#555">nodes (blue), topics (white), '
                 f'services (dashed); grey: the watchers, which only listen. Drawn from '
                 f'uav_collision_common/interface.py.</text>')
    parts.append("</svg>")
    return "\n".join(parts) + "\n"


def main() -> int:
    parser = argparse.ArgumentParser(description=__doc__)
    parser.add_argument("--out", type=Path, default=ROOT / "docs" / "node_graph.svg")
    options = parser.parse_args()
    options.out.write_text(svg())
    print(f"wrote {options.out}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
