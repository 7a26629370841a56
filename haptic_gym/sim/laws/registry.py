"""The registry of passivity-controller laws: each law is declared once, here or in a plugin.

A law is a :class:`PCLaw`: its name (the env's ``pc=``), its compiled force ``f_PC(k)``, the
parameters it reads from the loop's parameter record (each with its unit and how it follows
from the loop's configuration), the options a user may set (:class:`LawOption`) and the store
it keeps if any. The compiled tick (:mod:`haptic_gym.sim.tick`) dispatches on the law's code,
its position in the registry, never a number written by hand; the parameter record
(:func:`haptic_gym.sim.records.params_dtype`) holds every registered law's parameters by name;
the env's ``pc=`` choices, the baseline policies (:mod:`haptic_gym.controllers.policies`) and the
tables
(:mod:`baselines.benchmark`, :mod:`baselines.evaluate`) list :func:`pc_names`.

The built-in laws are declared in :mod:`haptic_gym.sim.laws.builtin`; their equations are
:mod:`haptic_gym.sim.passivity`'s. A law of your own lives in a module of your own (the guide is
``docs/adding_a_law.md``; the template ``docs/law_template.py`` in the repository), named before
the package compiles its tick, by either

- the environment variable ``HAPTIC_GYM_PC_LAWS`` (module names, comma-separated), or
- an entry point of the group ``haptic_gym.pc_laws`` in the distribution that ships it.

The registry is frozen the first time the tick or the law names are needed (importing
:mod:`haptic_gym.sim.tick`): the compiled dispatch is built from it, and numba's cache for the
package is keyed by the plugin modules' source as well as the package's
(:mod:`haptic_gym._compile_cache`), so a cached tick never runs without a law it should have.

Compiled signatures (numba ``njit`` functions, called per env inside the tick):

- ``force(loop, params, state) -> float``: ``f_PC(k)`` [N] at step 4 of the tick, from the
  state sensed at sample ``k`` (``state.observed_energy`` ``E_obsv(k)``, ``state.displacement``
  ``dx(k)``, ``state.ve_force`` ``f_2(k)``, ``state.reference_force`` ``f_2`` at the observed
  port, ``state.model_reference`` ``S + D``, ``state.model_free_reference`` ``E_mf``,
  ``state.pc_energy``, ``state.pc_proxy``), the loop record (``loop.servo_dt`` ``dT``,
  ``loop.encoder_resolution`` ``q``, ``loop.ve_kind``) and the env's parameters
  (``params.max_force``, ``params.physical_damping``, each law's own fields). It may move its own
  store (``state.pc_proxy``).
- ``observe(loop, params, state, displacement) -> None`` (optional): step 2, the law's store
  updated from the force the device applied over the last interval
  (``state.applied_force``, ``sat(f_1)``) and the new displacement ``dx(k)``
  (``state.displacement`` still holds ``dx(k - 1)`` there).
"""

from __future__ import annotations

import importlib
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from haptic_gym._compile_cache import plugin_law_modules

__all__ = [
    "STORES",
    "LawOption",
    "LawParameter",
    "LoopConfiguration",
    "ObservedSignals",
    "PCLaw",
    "law",
    "law_options",
    "pc_code",
    "pc_laws",
    "pc_names",
    "plug_laws",
    "register_pc_law",
]

#: The stores a law may keep in the loop's state record: a reservoir or tank's energy [J], or
#: a proxy's position [m].
STORES = ("pc_energy", "pc_proxy")

#: Field names of the parameter record that are the device's and the loop's, not a law's.
_RESERVED_FIELDS = frozenset({"transition", "max_force", "coulomb_friction", "ve", "slip",
                              "stick", "holding", "physical_damping"})


class LoopConfiguration(Protocol):
    """What a law's parameter reads of the loop's configuration
    (:class:`haptic_gym.sim.tick.ServoConfig` is one): the VE, the period, the device's limits,
    and the law's own options."""

    servo_dt: float
    encoder_resolution: float
    max_force: np.ndarray | float
    physical_damping: np.ndarray | float
    ve: Any

    def law_option(self, name: str) -> float: ...


@dataclass(frozen=True)
class LawOption:
    """A setting of one law that a user may choose (``law_options={name: value}`` of the
    loop's configuration, the env's and :func:`haptic_gym.tasks.contact.rollout.rollout`'s), read by
    the
    law's parameters through ``config.law_option(name)``.

    Attributes:
        name: its name; unique among all registered laws' options.
        default: its value when none is given.
        unit: its unit (``"1"`` for a ratio).
        doc: what it is and the rule it sets.
        minimum: the smallest value allowed.
        inclusive: whether ``minimum`` itself is allowed (``False``: the value must exceed it).

    Raises:
        ValueError: on an empty name or a default outside its own range.
    """

    name: str
    default: float
    unit: str
    doc: str
    minimum: float = -np.inf
    inclusive: bool = True

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"a law option's name must be a non-empty string, got {self.name!r}")
        self.check(self.default)

    def check(self, value: object) -> float:
        """``value`` as a float.

        Raises:
            ValueError: on a value that is not a finite number in the option's range, naming
                the option.
        """
        if isinstance(value, bool) or not isinstance(value, (int, float, np.floating,
                                                              np.integer)):
            raise ValueError(f"law option {self.name!r} must be a number, got {value!r}")
        number = float(value)
        within = number >= self.minimum if self.inclusive else number > self.minimum
        if not (np.isfinite(number) and within):
            bound = ">=" if self.inclusive else ">"
            raise ValueError(f"law option {self.name!r} must be finite and {bound} "
                             f"{self.minimum:g}, got {value!r}")
        return number


@dataclass(frozen=True)
class LawParameter:
    """A parameter of a law, one float per env, fixed during an episode.

    Attributes:
        field: its field in the parameter record (read in the compiled force as
            ``params.<field>``); unique among all registered laws.
        unit: its SI unit, as written in the tables (``"N s/m"``, ``"J"``, ``"N/m"``).
        doc: what it is and the equation it comes from.
        value: its value from the loop's configuration, a float or ``(num_envs,)``
            (``value(config)``, a :class:`LoopConfiguration`).
    """

    field: str
    unit: str
    doc: str
    value: Callable[[LoopConfiguration], np.ndarray | float]


@dataclass(frozen=True)
class ObservedSignals:
    """What a law's policy form can read of an env's observation, in SI units, one row per env
    (:class:`haptic_gym.controllers.policies.BaselinePolicy`).

    Attributes:
        displacement: ``dx(k)`` [m].
        predicted_energy: Eqn. 3's ``E_obsv(k) + f_2(k) dx(k)`` [J].
        deficit: ``E_obsv(k) - E_mf(k)`` against the model-free reference [J].
        model_deficit: ``E_obsv(k) - (S + D)(k)`` [J], or ``None`` without the privileged
            observation.
        servo_dt: ``dT`` [s].
        parameters: each law parameter's value for the nominal device (the largest over the
            env's batch), by field.
    """

    displacement: np.ndarray
    predicted_energy: np.ndarray
    deficit: np.ndarray
    model_deficit: np.ndarray | None
    servo_dt: float
    parameters: dict[str, float]


@dataclass(frozen=True)
class PCLaw:
    """A passivity-controller law, declared once.

    Attributes:
        name: the env's ``pc=`` name.
        summary: one line for the tables and the guide: the law and its source.
        force: the compiled force ``f_PC(k)`` (the module docstring gives the signature).
        parameters: the law's own parameters.
        options: the law's own settings (its parameters read them).
        observe: the compiled update of its store at step 2, or ``None``.
        store: the store of :data:`STORES` it keeps, or ``None``.
        damper: whether its force always opposes the motion (``f_PC dx >= 0`` with the motion,
            so a damping ``alpha = f_PC dT / dx`` expresses it).
        policy_damping: its damping ``alpha`` [N s/m] from the observation
            (:class:`ObservedSignals` in, ``(n,)`` out) for a law an agent's action can
            express; ``None`` for one that runs only as the env's ``pc=`` plug (it keeps a
            store the observation does not carry, or it is not a damper).
        privileged: whether its policy form reads the privileged observation.

    Raises:
        ValueError: on an empty name, a store not in :data:`STORES`, a parameter field that
            is the device's or repeated, or a policy form for a law that is not a damper or
            keeps a store.
    """

    name: str
    summary: str
    force: Any
    parameters: tuple[LawParameter, ...] = ()
    options: tuple[LawOption, ...] = ()
    observe: Any = None
    store: str | None = None
    damper: bool = True
    policy_damping: Callable[[ObservedSignals], np.ndarray] | None = None
    privileged: bool = False

    def __post_init__(self) -> None:
        if not (isinstance(self.name, str) and self.name):
            raise ValueError(f"a law's name must be a non-empty string, got {self.name!r}")
        if self.store is not None and self.store not in STORES:
            raise ValueError(f"law {self.name!r}: store must be one of {', '.join(STORES)} or "
                             f"None, got {self.store!r}")
        fields = [parameter.field for parameter in self.parameters]
        for name in fields:
            if name in _RESERVED_FIELDS or fields.count(name) > 1:
                raise ValueError(f"law {self.name!r}: parameter field {name!r} is the device's "
                                 f"or repeated")
        names = [option.name for option in self.options]
        if len(set(names)) < len(names):
            raise ValueError(f"law {self.name!r}: an option name is repeated")
        if self.policy_damping is not None and (self.store is not None or not self.damper):
            raise ValueError(f"law {self.name!r}: a law with a store, or one that is not a "
                             f"damper, runs as the env's plug and has no policy form")

    @property
    def plug_only(self) -> bool:
        """Whether it runs only as the env's ``pc=`` plug (no policy form)."""
        return self.policy_damping is None


@dataclass
class _Registry:
    laws: dict[str, PCLaw] = field(default_factory=dict)
    frozen: bool = False


_REGISTRY = _Registry()


def register_pc_law(pc_law: PCLaw) -> PCLaw:
    """Add ``pc_law`` to the registry (its code is the number of laws before it) and return it.

    Raises:
        ValueError: on a name or parameter field already registered.
        RuntimeError: once the registry is frozen (the tick is compiled from it): name the
            module in ``HAPTIC_GYM_PC_LAWS`` or the ``haptic_gym.pc_laws`` entry point instead.
    """
    if _REGISTRY.frozen:
        raise RuntimeError(
            f"cannot register {pc_law.name!r}: the servo tick has been compiled from the "
            f"registry; name the law's module in HAPTIC_GYM_PC_LAWS or the haptic_gym.pc_laws "
            f"entry point, so that it registers before the tick is built")
    if pc_law.name in _REGISTRY.laws:
        raise ValueError(f"a PC law named {pc_law.name!r} is registered already")
    taken = {p.field for known in _REGISTRY.laws.values() for p in known.parameters}
    for parameter in pc_law.parameters:
        if parameter.field in taken:
            raise ValueError(f"law {pc_law.name!r}: parameter field {parameter.field!r} is "
                             f"another law's")
    options = {o.name for known in _REGISTRY.laws.values() for o in known.options}
    for option in pc_law.options:
        if option.name in options:
            raise ValueError(f"law {pc_law.name!r}: option {option.name!r} is another law's")
    _REGISTRY.laws[pc_law.name] = pc_law
    return pc_law


def _freeze() -> None:
    if _REGISTRY.frozen:
        return
    # The built-in laws registered when haptic_gym.sim.laws was imported (its __init__ imports
    # them after this module); the plugins now.
    for module in plugin_law_modules():
        try:
            importlib.import_module(module)
        except ImportError as error:
            raise ImportError(f"the PC-law plugin module {module!r} (HAPTIC_GYM_PC_LAWS or the "
                              f"haptic_gym.pc_laws entry points) failed to import: {error}"
                              ) from error
    _REGISTRY.frozen = True


def pc_laws() -> tuple[PCLaw, ...]:
    """Every registered law in code order (built-ins, then plugins); freezes the registry."""
    _freeze()
    return tuple(_REGISTRY.laws.values())


def pc_names() -> tuple[str, ...]:
    """The ``pc=`` names, in code order."""
    return tuple(pc_law.name for pc_law in pc_laws())


def plug_laws() -> tuple[str, ...]:
    """The laws an agent's damping cannot express: they run as the env's ``pc=`` plug."""
    return tuple(pc_law.name for pc_law in pc_laws() if pc_law.plug_only)


def law_options() -> dict[str, LawOption]:
    """Every registered law's options, by name."""
    return {option.name: option for pc_law in pc_laws() for option in pc_law.options}


def law(name: str) -> PCLaw:
    """The law named ``name``.

    Raises:
        ValueError: on an unknown name, listing the registered ones.
    """
    laws = {pc_law.name: pc_law for pc_law in pc_laws()}
    if name not in laws:
        raise ValueError(f"unknown pc {name!r}; choose one of {', '.join(laws)}")
    return laws[name]


def pc_code(name: str) -> int:
    """The compiled tick's code of the law named ``name``: its position in the registry.

    Raises:
        ValueError: on an unknown name.
    """
    law(name)
    return pc_names().index(name)
