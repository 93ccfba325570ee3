"""Energy accounting. So far: the battery; the energy ledger of a tightening follows (task 12)."""
from __future__ import annotations

from dataclasses import dataclass

from .checks import check_dataclass

__all__ = ["Battery"]


@dataclass(frozen=True)
class Battery:
    """The tool's battery.

    Parameters
    ----------
    V : float
        Battery voltage [V].
    Q : float
        Capacity [A·s] (the data gives Ah; the loader converts).
    """

    V: float
    Q: float

    def __post_init__(self):
        check_dataclass(self, {"V": "positive", "Q": "positive"})

    @property
    def energy(self) -> float:
        """Stored energy ``V Q`` [J]."""
        return self.V * self.Q
