"""One-operation posing (paper 3.3): pin links, drag one, and every related joint moves at once.

Public API::

    q, report = solve_ik(kin, q0, [Pin("LeftFoot"), Pin("RightFoot"),
                                   Drag("LeftHand", p_world_target_m=p)], IkOptions())

See ``docs/ik.md`` for the conditions, weights versus levels, the damping
rule, the joint-limit strategy and the report.
"""

from modan_usd.solvers.ik.conditions import CenterOfMass, Condition, Drag, Pin, Posture
from modan_usd.solvers.ik.options import IkOptions
from modan_usd.solvers.ik.report import ConditionResidual, IkReport, IkStatus, IterationRecord
from modan_usd.solvers.ik.session import DragSession
from modan_usd.solvers.ik.solver import IkSolver, solve_ik

__all__ = [
    "CenterOfMass",
    "Condition",
    "ConditionResidual",
    "Drag",
    "DragSession",
    "IkOptions",
    "IkReport",
    "IkSolver",
    "IkStatus",
    "IterationRecord",
    "Pin",
    "Posture",
    "solve_ik",
]
