"""What one sweep of Pinocchio over every frame returns (:meth:`.dynamics.DynamicsWorkspace.sweep`).

The stacked per-frame quantities; the inertia's inverse and factors are
computed on first use, and the frames a sweep copies from the other buffer
slot are settled when ``M`` is first read (:mod:`.sweep_slots`).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from modan_usd.solvers.motion.inertia_factor import InertiaFactor


@dataclass(frozen=True, eq=False)
class Sweep:
    """Per-frame dynamics quantities, stacked over frames.

    Attributes:
        g: (F, nv) inverse-dynamics generalized forces ``M a + b``, or None for a sweep of positions only.
        inertia: (F, nv, nv) the slot's array of the joint-space inertia (read :attr:`M`), or None.
        J_points: (F, P, 3, nv) Jacobians of the contact points (world axes).
        p_points: (F, P, 3) world positions of the contact points, m.
        R_root: (F, 3, 3) root rotation in the world.
        p_root: (F, 3) root position, m.
        com: (F, 3) centre of mass, m.
        inverse: Computes ``M^-1`` on first use (see :attr:`Minv`), or None without inertia.
        factorize: Computes the factors of ``M`` on first use (see :attr:`factor`), or None without inertia.
        settle: Completes ``M`` (the frames still to copy from the other slot) before it is read, or None.
    """

    g: np.ndarray | None
    inertia: np.ndarray | None
    J_points: np.ndarray
    p_points: np.ndarray
    R_root: np.ndarray
    p_root: np.ndarray
    com: np.ndarray
    inverse: Callable[[], np.ndarray] | None = field(default=None, repr=False)
    factorize: Callable[[], InertiaFactor] | None = field(default=None, repr=False)
    settle: Callable[[], None] | None = field(default=None, repr=False)

    @property
    def M(self) -> np.ndarray | None:  # noqa: N802 (the maths' name)
        """(F, nv, nv) joint-space inertia (its copied frames settled first), or None when not asked for."""
        if self.settle is not None:
            self.settle()
        return self.inertia

    @property
    def Minv(self) -> np.ndarray | None:  # noqa: N802 (the maths' name)
        """(F, nv, nv) ``M^-1`` (``computeMinverse``), computed when first asked for (None without inertia).

        Trial motions of the line search that are not accepted never need it.
        """
        return None if self.inverse is None else self.inverse()

    @property
    def factor(self) -> InertiaFactor | None:
        """``M = U D U^T`` of every frame (:mod:`.inertia_factor`), computed when first asked for (None without M).

        What the passes solve with instead of :attr:`Minv`; trial motions that are not accepted never need it.
        """
        return None if self.factorize is None else self.factorize()
