"""Pictures of block diagrams, drawn from the same wiring that builds the model.

:func:`draw` derives every arrow from the signal names of a
:class:`~nutrunner_lib.models.blockdiagram.BlockDiagram` (the one description that
``BlockDiagram.system`` turns into a python-control model), so the picture cannot drift from the
model; the only extra information is where each block sits.
"""
from __future__ import annotations

import re

import matplotlib.pyplot as plt
import numpy as np
from matplotlib.patches import Circle, FancyBboxPatch

from ..models.blockdiagram import BlockDiagram

__all__ = ["draw"]

#: Inches of figure per unit of the blocks' positions (closer, and the names of signals and
#: sums would overlap).
INCHES_PER_UNIT = 1.0
#: Font sizes [pt] at the figure's natural size: a block's label (its gain or operator), a
#: signal's name, a sum's sign, a block's name (small, grey), the title. A diagram prints at
#: 0.56-0.65 of its natural size (the widest, task 3's, at the text width): signals at
#: 5.6-6.5 pt, block labels at 6.7-7.8 pt, names at 4.5-5.2 pt (at 8, 10 and 6 pt task 3's
#: printed at 4.5, 5.6 and 3.4 pt).
FONT = {"block": 12, "signal": 10, "sign": 12, "name": 8, "title": 11}


def draw(diagram: BlockDiagram, ax=None, width=0.9, height=0.6, radius=0.17):
    """Draw the diagram; every arrow comes from the wiring. Returns the axes.

    Blocks with ``flip=True`` point right-to-left (feedback paths). A feedback arrow runs at
    the y-level given in ``lanes`` for ``(signal, consumer)``, else at the consumer's level.
    """
    if ax is None:
        xs = [b.pos[0] for b in diagram.blocks] + [p[0] for p in diagram.input_pos.values()]
        ys = [b.pos[1] for b in diagram.blocks] + list(diagram.lanes.values())
        _, ax = plt.subplots(figsize=(INCHES_PER_UNIT * (max(xs) - min(xs) + 2.5),
                                      INCHES_PER_UNIT * (max(ys) - min(ys) + 1.6)))
    producers = {b.output: b for b in diagram.blocks}

    def half(b):
        return radius if b.kind == "sum" else width / 2

    def out_port(b):
        d = -1.0 if b.flip else 1.0
        return (b.pos[0] + d * half(b), b.pos[1]), d

    for b in diagram.blocks:
        x, y = b.pos
        if b.kind == "sum":
            ax.add_patch(Circle((x, y), radius, fill=False, lw=1.2))
        else:
            ax.add_patch(FancyBboxPatch((x - width / 2, y - height / 2), width, height,
                                        boxstyle="round,pad=0.02", fill=False, lw=1.2))
            ax.text(x, y, b.label, ha="center", va="center", fontsize=FONT["block"])
        if b.kind != "sum":     # a sum's name goes where none of its signs is (below)
            ax.text(x, y - height / 2 - 0.06, b.name, ha="center", va="top", fontsize=FONT["name"],
                    color="0.5")

    def arrow(points):
        pts = [tuple(points[0])]
        for q in points[1:]:
            if np.hypot(q[0] - pts[-1][0], q[1] - pts[-1][1]) > 1e-9:
                pts.append(tuple(q))
        pts = np.asarray(pts, float)
        ax.plot(pts[:-1, 0], pts[:-1, 1], color="k", lw=1.0)
        ax.annotate("", xy=pts[-1], xytext=pts[-2],
                    arrowprops=dict(arrowstyle="-|>", color="k", lw=1.0,
                                    shrinkA=0, shrinkB=0))

    taps = {}
    signs = {}                  # per sum, the corners its signs take: ("upper", "left"), ...
    for consumer in diagram.blocks:
        cx0, cy = consumer.pos
        n_side = max(len(consumer.inputs) - 1, 1)
        for k, (signed, sig) in enumerate(zip(consumer.inputs, consumer.signals_in, strict=True)):
            # several inputs entering a sum from below/above are spread over its rim
            dx = (k - 1 - (n_side - 1) / 2) * 1.1 * radius / max(n_side, 2) * 2 \
                if consumer.kind == "sum" and k > 0 and n_side > 1 else 0.0
            cx = cx0 + dx
            src = producers.get(sig)
            if src is not None:
                start, d = out_port(src)
            else:
                start, d = diagram.input_pos.get(sig, (cx - 1.5, cy)), 1.0
            lane = diagram.lanes.get((sig, consumer.name))
            minus = "\u2212" if signed.startswith("-") else "+"
            if consumer.kind == "sum" and k > 0:
                level = start[1] if lane is None else lane
                below = level < cy
                rim = np.sqrt(max(radius ** 2 - dx ** 2, 0.0))
                end = (cx, cy - rim if below else cy + rim)
                if (cx - start[0]) * d > 0 and lane is None:
                    pts = [start, (cx, start[1]), end]
                else:
                    xo = start[0] + 0.3 * d
                    pts = [start, (xo, start[1]), (xo, level), (cx, level), end]
                signs.setdefault(consumer.name, set()).update(
                    {("lower" if below else "upper", "right" if dx >= 0 else "left"),
                     ("enters", "lower" if below else "upper")})
                ax.text(cx + (0.07 if dx >= 0 else -0.07), end[1] + (-0.05 if below else 0.05),
                        minus, ha="left" if dx >= 0 else "right",
                        va="top" if below else "bottom", fontsize=FONT["sign"], color="tab:red"
                        if signed.startswith("-") else "k")
            else:
                e = -1.0 if consumer.flip else 1.0
                end = (cx0 - e * half(consumer), cy)
                if d == e and (end[0] - start[0]) * e > 0 and lane is None:
                    xm = end[0] - e * 0.3 if abs(start[1] - cy) > 1e-9 else end[0]
                    pts = [start, (xm, start[1]), (xm, cy), end]
                else:
                    level = cy if lane is None else lane
                    xo = start[0] + 0.3 * d
                    xi = end[0] - 0.3 * e
                    pts = [start, (xo, start[1]), (xo, level), (xi, level), (xi, cy), end]
                if consumer.kind == "sum":
                    signs.setdefault(consumer.name, set()).add(
                        ("upper", "left" if e > 0 else "right"))
                    ax.text(end[0] - 0.03 * e, cy + 0.05, minus, ha="right" if e > 0
                            else "left", va="bottom", fontsize=FONT["sign"], color="tab:red"
                            if signed.startswith("-") else "k")
            arrow(pts)
            taps.setdefault(sig, set()).add((round(pts[1][0], 6), round(pts[1][1], 6)))
    for sig in diagram.outputs:
        src = producers.get(sig)
        if src is None:
            continue
        start, d = out_port(src)
        if not any(sig in b.signals_in and abs(b.pos[1] - src.pos[1]) < 1e-9 and
                   (b.pos[0] - src.pos[0]) * d > 0 for b in diagram.blocks):
            arrow([start, (start[0] + 0.7 * d, start[1])])
            taps.setdefault(sig, set()).add("out")
    for b in diagram.blocks:
        if b.kind == "sum":
            # its output's name is written above its out port: that corner is taken too
            out_corner = ("upper", "left" if b.flip else "right")
            _name_sum(ax, b, radius, signs.get(b.name, set()) | {out_corner})
    for b in diagram.blocks:
        (x, y), d = out_port(b)
        ax.text(x + 0.06 * d, y + 0.05, _signal_label(b.output), fontsize=FONT["signal"],
                color="tab:blue", ha="left" if d > 0 else "right", va="bottom")
        if len(taps.get(b.output, ())) > 1:
            ax.plot([x + 0.3 * d], [y], "o", color="k", ms=3)
    for sig in diagram.inputs:
        x, y = diagram.input_pos.get(sig, (0, 0))
        ax.text(x, y + 0.05, _signal_label(sig), fontsize=FONT["signal"], color="tab:blue",
                ha="left", va="bottom")
    ax.set_aspect("equal")
    ax.autoscale_view()
    ax.margins(0.03)
    ax.axis("off")
    ax.set_title(diagram.name, fontsize=FONT["title"])
    return ax




#: Where a sum's name may go, in order of preference: a corner beside the circle.
SUM_NAME_CORNERS = (("lower", "left"), ("upper", "right"), ("lower", "right"),
                    ("upper", "left"))


def _name_sum(ax, b, radius: float, taken: set) -> None:
    """A sum's name, small and grey, at the first corner none of its signs takes.

    Where every corner is taken (three inputs and the output's name), centred above or below
    the circle, on a side no input enters from.
    """
    free = next((c for c in SUM_NAME_CORNERS if c not in taken), None)
    x, y = b.pos
    if free is None:
        up = ("enters", "upper") not in taken
        ax.text(x, y + (radius + 0.08 if up else -radius - 0.08), b.name, ha="center",
                va="bottom" if up else "top", fontsize=FONT["name"], color="0.5")
        return
    vertical, side = free
    ax.text(x + (0.9 if side == "right" else -0.9) * radius,
            y + (radius + 0.02 if vertical == "upper" else -radius - 0.02), b.name,
            ha="left" if side == "right" else "right",
            va="bottom" if vertical == "upper" else "top", fontsize=FONT["name"], color="0.5")


def _signal_label(name: str) -> str:
    """A signal's name as mathematics: ``omega_ref`` as ω_ref, ``di_dt`` as i with a dot."""
    greek = {"omega": r"\omega", "alpha": r"\alpha", "tau": r"\tau"}
    derivative = re.fullmatch(r"d([a-z]+)_dt", name)
    if derivative:
        return rf"$\dot{{{greek.get(derivative.group(1), derivative.group(1))}}}$"
    base, _, sub = name.partition("_")
    base = greek.get(base, base)
    return f"${base}_{{{sub}}}$" if sub else f"${base}$"
