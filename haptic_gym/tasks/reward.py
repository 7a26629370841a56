"""One reward-table machinery for every task: a task's per-step cost is a table of terms
(:class:`RewardTerm`), from which its weights record (:func:`reward_weights_class`), its
per-step bound and its docs' table derive."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from typing import Any

__all__ = ["TERMINATION_DOC", "RewardTerm", "reward_weights_class"]


@dataclass(frozen=True)
class RewardTerm:
    """One term of a task's per-step cost, declared once (a row of its reward table, e.g.
    :data:`haptic_gym.tasks.contact.task.REWARD_TABLE`): the weights record
    (:func:`reward_weights_class`), the term names, one step's cost at full scale
    (``per_step_bound``) and the environment pages' reward table all derive from the rows; the
    task's compiled step computes the terms in row order.

    Attributes:
        name: its name, in ``info`` and as a weight.
        weight: its default weight.
        full_scale: its value in a step at full scale (every term is dimensionless, forces in
            the task's force scale ``F``, energies in ``E_unit = F^2 / (2 K)``).
        formula: its value per step, as the docs print it.
        doc: what it prices.
    """

    name: str
    weight: float
    full_scale: float
    formula: str
    doc: str


#: The weight of the termination penalty: paid once when the episode ends unstable, in units
#: of one step's cost at full scale per step the episode was cut short by.
TERMINATION_DOC = (
    "paid once when the episode ends unstable, in units of one step's cost at full scale (the "
    "weighted sum of the terms' full scales) per step the episode was cut short by. It deters "
    "ending early as long as the per-step cost stays below full scale; an agent whose steps "
    "cost more than that could still gain by ending early, which the evaluation reports "
    "(terminated_unstable)")


def _check_weights(self: Any) -> None:
    for f in dataclasses.fields(self):
        value = getattr(self, f.name)
        if not (isinstance(value, (int, float)) and math.isfinite(value) and value >= 0):
            raise ValueError(f"{type(self).__name__}.{f.name} must be a finite number >= 0, "
                             f"got {value!r}")


def reward_weights_class(name: str, table: tuple[RewardTerm, ...], table_name: str,
                         module: str) -> type:
    """A frozen dataclass of a reward table's weights: one field per row (its default the
    row's weight), then ``termination``, and ``per_step_bound``, one step's cost at full
    scale (the weighted sum of the terms' full scales). ``table_name`` is the table's name as
    the docstring cites it; ``module`` the module the class is pickled and documented from."""
    attributes = "\n".join(f"    {term.name}: ``{term.formula}``, {term.doc}."
                            for term in table)
    doc = (f"Weights of the per-step cost; the reward is minus the weighted sum. One field per "
           f"row of :data:`{table_name}` (its default the row's weight), then ``termination``."
           f"\n\nAttributes:\n{attributes}\n    termination: {TERMINATION_DOC}.\n\nRaises:\n"
           f"    ValueError: naming the weight that is negative or not a finite number.\n")
    fields = [(term.name, float, dataclasses.field(default=term.weight)) for term in table]
    fields.append(("termination", float, dataclasses.field(default=1.0)))

    def per_step_bound(self: Any) -> float:
        """The cost of one step at full scale: the weighted sum of the terms' full scales."""
        bound = 0.0
        for term in table:
            bound += getattr(self, term.name) * term.full_scale
        return bound

    cls = dataclasses.make_dataclass(
        name, fields, frozen=True,
        namespace={"__post_init__": _check_weights, "per_step_bound": property(per_step_bound)})
    cls.__module__ = module
    cls.__doc__ = doc
    return cls


