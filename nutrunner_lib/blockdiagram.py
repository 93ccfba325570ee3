"""Block diagrams wired by signal name: one description, a python-control model and a picture.

A :class:`BlockDiagram` is a list of named blocks (gains, integrators, transfer functions and
summing junctions). Each block names the signals it reads and the one signal it writes. From
that single description

* :meth:`BlockDiagram.system` builds the linear model with ``control.interconnect``, which
  connects blocks by matching signal names (the Python counterpart of a Simulink diagram);
* :meth:`BlockDiagram.draw` draws the diagram, deriving every arrow from the same wiring, so the
  picture cannot drift from the model; the only extra information is where each block sits;
* :meth:`BlockDiagram.netlist` lists the wiring as text.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from ._lazy import ct
import numpy as np

from .checks import ParameterError

__all__ = ["Block", "BlockDiagram", "gain", "integrator", "summer", "transfer"]

KINDS = ("gain", "integrator", "sum", "tf")


@dataclass(frozen=True)
class Block:
    """One block of a diagram.

    Parameters
    ----------
    name : str
        Unique block name.
    kind : {'gain', 'integrator', 'sum', 'tf'}
        What the block does.
    inputs : tuple of str
        Signals the block reads. For a sum, a leading ``-`` subtracts the signal.
    output : str
        The signal the block writes.
    value : float or (num, den)
        The gain, or numerator and denominator coefficients of a transfer function.
    label : str
        Text shown inside the block in the picture (matplotlib mathtext allowed).
    pos : (float, float)
        Centre of the block in the picture [diagram units].
    flip : bool
        Draw the block pointing right-to-left (a feedback path).
    """

    name: str
    kind: str
    inputs: tuple[str, ...]
    output: str
    value: float | tuple = 1.0
    label: str = ""
    pos: tuple[float, float] = (0.0, 0.0)
    flip: bool = False

    def __post_init__(self):
        if self.kind not in KINDS:
            raise ParameterError(f"block {self.name!r}: kind = {self.kind!r}: expected one of "
                                 f"{KINDS}")
        if self.kind != "sum" and len(self.inputs) != 1:
            raise ParameterError(f"block {self.name!r}: a {self.kind} block takes exactly one "
                                 f"input signal, got {self.inputs!r}")

    @property
    def signals_in(self) -> tuple[str, ...]:
        """Input signal names without sign prefixes."""
        return tuple(s.lstrip("+-") for s in self.inputs)

    def system(self):
        """The block as a named python-control system."""
        if self.kind == "sum":
            return ct.summing_junction(inputs=list(self.inputs), output=self.output,
                                       name=self.name)
        if self.kind == "gain":
            num, den = [float(self.value)], [1.0]
        elif self.kind == "integrator":
            num, den = [1.0], [1.0, 0.0]
        else:
            num, den = self.value
        return ct.tf(num, den, inputs=self.inputs[0], outputs=self.output, name=self.name)


def gain(name, signal_in, signal_out, k, label=None, pos=(0, 0), flip=False):
    """A gain block ``signal_out = k * signal_in``."""
    return Block(name, "gain", (signal_in,), signal_out, float(k), label or name, pos, flip)


def integrator(name, signal_in, signal_out, label=r"$\int$", pos=(0, 0)):
    """An integrator block ``d(signal_out)/dt = signal_in``."""
    return Block(name, "integrator", (signal_in,), signal_out, 1.0, label, pos)


def transfer(name, signal_in, signal_out, num, den, label=None, pos=(0, 0)):
    """A transfer-function block ``num(s)/den(s)``."""
    return Block(name, "tf", (signal_in,), signal_out, (tuple(num), tuple(den)), label or name,
                 pos)


def summer(name, inputs, signal_out, pos=(0, 0)):
    """A summing junction; prefix a signal with ``-`` to subtract it."""
    return Block(name, "sum", tuple(inputs), signal_out, 1.0, "", pos)


@dataclass(frozen=True)
class BlockDiagram:
    """A diagram of named blocks wired by signal name.

    Parameters
    ----------
    name : str
        Name of the resulting system.
    blocks : tuple of Block
        The blocks.
    inputs : tuple of str
        External input signals.
    outputs : tuple of str
        Signals exposed as outputs of the system.
    input_pos : dict
        Where each external input enters the picture [diagram units].
    lanes : dict
        Optional y-level of a feedback path, keyed by ``(signal, consuming block)``.
    """

    name: str
    blocks: tuple[Block, ...]
    inputs: tuple[str, ...]
    outputs: tuple[str, ...]
    input_pos: dict = field(default_factory=dict)
    lanes: dict = field(default_factory=dict)

    def __post_init__(self):
        names = [b.name for b in self.blocks]
        dupes = sorted({n for n in names if names.count(n) > 1})
        if dupes:
            raise ParameterError(f"diagram {self.name!r}: duplicate block names {dupes}")
        produced = [b.output for b in self.blocks]
        twice = sorted({s for s in produced if produced.count(s) > 1})
        if twice:
            raise ParameterError(f"diagram {self.name!r}: signals written by more than one "
                                 f"block: {twice}")
        known = set(produced) | set(self.inputs)
        for b in self.blocks:
            missing = [s for s in b.signals_in if s not in known]
            if missing:
                raise ParameterError(f"diagram {self.name!r}: block {b.name!r} reads "
                                     f"{missing}, which no block writes and which is not an "
                                     f"input; expected one of {sorted(known)}")
        for s in self.outputs:
            if s not in known:
                raise ParameterError(f"diagram {self.name!r}: output {s!r} is not a signal of "
                                     f"the diagram; expected one of {sorted(known)}")

    # --- the model -----------------------------------------------------------------------------
    def system(self):
        """The linear model, built by ``control.interconnect`` from the signal names.

        An integrator's state is named after the signal it writes (``i``, ``omega``); the states
        of a transfer-function block are ``<block>_x0, <block>_x1, ...``.
        """
        systems = [b.system() for b in self.blocks]
        states = []
        for b, sys in zip(self.blocks, systems):
            n = (sys if isinstance(sys, ct.StateSpace) else ct.ss(sys)).nstates
            states += [b.output] if b.kind == "integrator" else \
                [f"{b.name}_x{k}" for k in range(n)]
        return ct.interconnect(systems, inplist=list(self.inputs), outlist=list(self.outputs),
                               inputs=list(self.inputs), outputs=list(self.outputs),
                               states=states, name=self.name)

    def block(self, name: str) -> Block:
        """The block called ``name``."""
        for b in self.blocks:
            if b.name == name:
                return b
        raise KeyError(f"diagram {self.name!r} has no block {name!r}; blocks: "
                       f"{[b.name for b in self.blocks]}")

    def replace_blocks(self, **values) -> "BlockDiagram":
        """A copy with the ``value`` of the named blocks replaced (e.g. new gains)."""
        names = {b.name for b in self.blocks}
        unknown = sorted(set(values) - names)
        if unknown:
            raise KeyError(f"diagram {self.name!r} has no block(s) {unknown}")
        blocks = tuple(dataclasses.replace(b, value=values[b.name]) if b.name in values else b
                       for b in self.blocks)
        return dataclasses.replace(self, blocks=blocks)

    def extend(self, name, blocks, inputs, outputs, input_pos=None, lanes=None):
        """A larger diagram: these blocks plus new ones (e.g. a controller around a plant)."""
        return BlockDiagram(name, self.blocks + tuple(blocks), tuple(inputs), tuple(outputs),
                            {**self.input_pos, **(input_pos or {})},
                            {**self.lanes, **(lanes or {})})

    def netlist(self) -> str:
        """The wiring as text, one block a line."""
        rows = []
        for b in self.blocks:
            if b.kind == "sum":
                what = " ".join(s if s.startswith("-") else "+" + s for s in b.inputs)
                rows.append(f"{b.name:>10}  sum         {what} -> {b.output}")
            else:
                value = {"gain": lambda: f"{b.value:.6g}", "integrator": lambda: "1/s",
                         "tf": lambda: f"{b.value[0]}/{b.value[1]}"}[b.kind]()
                rows.append(f"{b.name:>10}  {b.kind:<10}  {b.inputs[0]} -> {b.output}"
                            f"   [{value}]")
        rows.append(f"{'inputs':>10}  {', '.join(self.inputs)}")
        rows.append(f"{'outputs':>10}  {', '.join(self.outputs)}")
        return "\n".join(rows)

    # --- the picture ---------------------------------------------------------------------------
    def draw(self, ax=None, width=0.9, height=0.6, radius=0.17):
        """Draw the diagram; every arrow comes from the wiring. Returns the axes.

        Blocks with ``flip=True`` point right-to-left (feedback paths). A feedback arrow runs at
        the y-level given in ``lanes`` for ``(signal, consumer)``, else at the consumer's level.
        """
        import matplotlib.pyplot as plt
        from matplotlib.patches import Circle, FancyBboxPatch

        if ax is None:
            xs = [b.pos[0] for b in self.blocks] + [p[0] for p in self.input_pos.values()]
            ys = [b.pos[1] for b in self.blocks] + list(self.lanes.values())
            _, ax = plt.subplots(figsize=(1.0 * (max(xs) - min(xs) + 2.5),
                                          1.0 * (max(ys) - min(ys) + 1.6)))
        producers = {b.output: b for b in self.blocks}

        def half(b):
            return radius if b.kind == "sum" else width / 2

        def out_port(b):
            d = -1.0 if b.flip else 1.0
            return (b.pos[0] + d * half(b), b.pos[1]), d

        for b in self.blocks:
            x, y = b.pos
            if b.kind == "sum":
                ax.add_patch(Circle((x, y), radius, fill=False, lw=1.2))
            else:
                ax.add_patch(FancyBboxPatch((x - width / 2, y - height / 2), width, height,
                                            boxstyle="round,pad=0.02", fill=False, lw=1.2))
                ax.text(x, y, b.label, ha="center", va="center", fontsize=10)
            if b.kind == "sum":     # name above: feedback arrows and signs come from below
                ax.text(x - radius * 0.9, y + radius + 0.02, b.name, ha="right", va="bottom",
                        fontsize=6, color="0.5")
            else:
                ax.text(x, y - height / 2 - 0.06, b.name, ha="center", va="top", fontsize=6,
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
        for consumer in self.blocks:
            cx0, cy = consumer.pos
            n_side = max(len(consumer.inputs) - 1, 1)
            for k, (signed, sig) in enumerate(zip(consumer.inputs, consumer.signals_in)):
                # several inputs entering a sum from below/above are spread over its rim
                dx = (k - 1 - (n_side - 1) / 2) * 1.1 * radius / max(n_side, 2) * 2 \
                    if consumer.kind == "sum" and k > 0 and n_side > 1 else 0.0
                cx = cx0 + dx
                src = producers.get(sig)
                if src is not None:
                    start, d = out_port(src)
                else:
                    start, d = self.input_pos.get(sig, (cx - 1.5, cy)), 1.0
                lane = self.lanes.get((sig, consumer.name))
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
                    ax.text(cx + (0.07 if dx >= 0 else -0.07), end[1] + (-0.05 if below else 0.05),
                            minus, ha="left" if dx >= 0 else "right",
                            va="top" if below else "bottom", fontsize=10, color="tab:red"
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
                        ax.text(end[0] - 0.03 * e, cy + 0.05, minus, ha="right" if e > 0
                                else "left", va="bottom", fontsize=10, color="tab:red"
                                if signed.startswith("-") else "k")
                arrow(pts)
                taps.setdefault(sig, set()).add((round(pts[1][0], 6), round(pts[1][1], 6)))
        for sig in self.outputs:
            src = producers.get(sig)
            if src is None:
                continue
            start, d = out_port(src)
            if not any(sig in b.signals_in and abs(b.pos[1] - src.pos[1]) < 1e-9 and
                       (b.pos[0] - src.pos[0]) * d > 0 for b in self.blocks):
                arrow([start, (start[0] + 0.7 * d, start[1])])
                taps.setdefault(sig, set()).add("out")
        for b in self.blocks:
            (x, y), d = out_port(b)
            ax.text(x + 0.06 * d, y + 0.05, _signal_label(b.output), fontsize=8,
                    color="tab:blue", ha="left" if d > 0 else "right", va="bottom")
            if len(taps.get(b.output, ())) > 1:
                ax.plot([x + 0.3 * d], [y], "o", color="k", ms=3)
        for sig in self.inputs:
            x, y = self.input_pos.get(sig, (0, 0))
            ax.text(x, y + 0.05, _signal_label(sig), fontsize=8, color="tab:blue",
                    ha="left", va="bottom")
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.margins(0.03)
        ax.axis("off")
        ax.set_title(self.name, fontsize=10)
        return ax


def _signal_label(name: str) -> str:
    greek = {"omega": r"\omega", "alpha": r"\alpha", "tau": r"\tau"}
    base, _, sub = name.partition("_")
    base = greek.get(base, base)
    return f"${base}_{{{sub}}}$" if sub else f"${base}$"
