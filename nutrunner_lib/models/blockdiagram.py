"""Block diagrams wired by signal name: one description, a python-control model and a picture.

A :class:`BlockDiagram` is a list of named blocks (gains, integrators, transfer functions and
summing junctions). Each block names the signals it reads and the one signal it writes. From
that single description

* :meth:`BlockDiagram.system` builds the linear model with ``control.interconnect``, which
  connects blocks by matching signal names (the Python counterpart of a Simulink diagram);
* :func:`nutrunner_lib.display.diagrams.draw` draws the diagram, deriving every arrow from the
  same wiring, so the picture cannot drift from the model; the only extra information is where
  each block sits (``Block.pos``, ``BlockDiagram.input_pos`` and ``lanes``);
* :meth:`BlockDiagram.netlist` lists the wiring as text.
"""
from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

from .._lazy import ct
from ..checks import ParameterError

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
        for b, sys in zip(self.blocks, systems, strict=True):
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

    def replace_blocks(self, **values) -> BlockDiagram:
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
                # only the lambda of the block's kind is called (a tf's value is no number)
                value = {"gain": lambda b=b: f"{b.value:.6g}", "integrator": lambda: "1/s",
                         "tf": lambda b=b: f"{b.value[0]}/{b.value[1]}"}[b.kind]()
                rows.append(f"{b.name:>10}  {b.kind:<10}  {b.inputs[0]} -> {b.output}"
                            f"   [{value}]")
        rows.append(f"{'inputs':>10}  {', '.join(self.inputs)}")
        rows.append(f"{'outputs':>10}  {', '.join(self.outputs)}")
        return "\n".join(rows)
