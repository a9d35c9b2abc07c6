"""Reading strategies: how the closed loop judges a press and what it changes before the next one.

A strategy is a small object behind one registry. The loop (:func:`learn.closed_loop.loop.line_reader`)
asks it three things: how many presses a location may take (:meth:`Strategy.max_attempts`), the
quality and correction of a press (``(q̂, Δû)``, Δû in mm/deg over ``[x, y, z, roll, pitch, yaw]``:
the policy on the tactile image, or the strategy's own :meth:`Strategy.assess`), and which part of Δû
to apply (:meth:`Strategy.step`). Presses judged by the policy are batched across the lines read in
lockstep (:func:`judge`); a strategy that overrides :meth:`Strategy.assess` judges its presses one by
one. The paper's four strategies and the twin's upper bound:

============ ======================================================================================
``single``   one press per location (Tmax = 1); the policy's q̂ is only reported
``retry``    re-press the same pose until q̂ ≥ τq (no correction)
``position`` apply the position part of Δû (x, y, z)
``full``     apply position and orientation (x, y, z, roll, pitch)
``oracle``   the inspector's verdict and the true correction to the ideal pose (needs no policy)
============ ======================================================================================

Adding a strategy is one class here (or in a user's module imported before the run)::

    @register_strategy("depth_only")
    class DepthOnly(Strategy):
        def step(self, du):
            out = np.zeros(6)
            out[2] = du[2]
            return out

and ``braille-read 'strategies=[depth_only]'`` selects it.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import ClassVar

import numpy as np

from plates.layout import Plate
from twin.kinematics import matrix_to_pose, pose_delta
from twin.world import PressResult, TwinWorld

PolicyFn = Callable[[np.ndarray], tuple[float, np.ndarray]]  # image → (q̂, Δû (6,) mm/deg); may have .batch


@dataclass(frozen=True)
class Location:
    """What the loop knows of the location being read, and what only the twin knows (for the oracle)."""

    plate: Plate
    line: int
    k: int
    ideal_T_PS: np.ndarray  # 4 × 4, the ideal sensor pose in P (mm)
    u_true_ideal: np.ndarray  # the ideal contact pose on the *actual* plate, in B (mm, deg): twin-only


class Strategy:
    """The base: a policy-driven strategy that applies no correction (subclasses override)."""

    name: ClassVar[str] = ""
    needs_policy: ClassVar[bool] = True
    applied: ClassVar[int] = 0  # how many leading components of Δû = [x, y, z, roll, pitch, yaw] step applies

    def __init__(self, policy: PolicyFn | None = None):
        if self.needs_policy and policy is None:
            raise ValueError(f"strategy={self.name!r} needs a policy checkpoint")
        self.policy = policy

    def max_attempts(self, t_max: int) -> int:
        """Presses allowed at one location, given the loop's ``t_max``."""
        return t_max

    def assess(self, world: TwinWorld, press: PressResult, loc: Location) -> tuple[float, np.ndarray]:
        """``(q̂, Δû)`` of a press: the policy on its tactile image (and its location, where the policy takes it).

        ``press`` is the press as the loop keeps it: its image, poses and force, not the frame's maps
        (``press.frame.depth_mm`` and the like are ``None``: :func:`learn.closed_loop.loop._kept`).
        """
        return policy_answers(self.policy, [press.frame.image], [loc])[0]

    def step(self, du: np.ndarray) -> np.ndarray:
        """The part of Δû (6,) to add to the command before the next press (bounded by the loop)."""
        out = np.zeros(6)
        out[:self.applied] = du[:self.applied]
        return out

    @property
    def judged_by_policy(self) -> bool:
        """Whether a press's ``(q̂, Δû)`` is the policy's on its image (so it can be batched)."""
        return self.needs_policy and type(self).assess is Strategy.assess

    def batch_key(self) -> tuple:
        """Presses with equal keys are judged in one call: one policy's, or one strategy's own."""
        return ("policy", id(self.policy)) if self.judged_by_policy else ("strategy", id(self))


def policy_answers(policy: PolicyFn, images: list[np.ndarray], locations: list[Location] | None = None
                   ) -> list[tuple[float, np.ndarray]]:
    """A policy on many images: its ``batch`` where it has one, else image by image.

    A policy that takes each image's location (``Policy.grid``: trained with the expected grid) gets
    ``locations`` too.
    """
    if getattr(policy, "grid", False):
        return list(policy.batch(images, locations))
    batch = getattr(policy, "batch", None)
    return list(batch(images)) if batch is not None else [policy(im) for im in images]


def judge(strategy: Strategy, queries: list) -> list[tuple[float, np.ndarray]]:
    """``(q̂, Δû)`` of each query (:class:`learn.closed_loop.loop.Query`) by ``strategy``."""
    if strategy.judged_by_policy:
        return policy_answers(strategy.policy, [q.press.frame.image for q in queries], [q.loc for q in queries])
    return [strategy.assess(q.world, q.press, q.loc) for q in queries]


_REGISTRY: dict[str, type[Strategy]] = {}


def register_strategy(name: str) -> Callable[[type[Strategy]], type[Strategy]]:
    """Class decorator: make a :class:`Strategy` subclass selectable by ``name`` in the config."""

    def add(cls: type[Strategy]) -> type[Strategy]:
        if name in _REGISTRY and _REGISTRY[name] is not cls:
            raise ValueError(f"strategy {name!r} is already registered ({_REGISTRY[name].__qualname__})")
        cls.name = name
        _REGISTRY[name] = cls
        return cls

    return add


def strategy_names() -> list[str]:
    """Registered strategies, in registration order."""
    return list(_REGISTRY)


def strategy_class(name: str) -> type[Strategy]:
    """The class registered as ``name``.

    Raises:
        ValueError: naming the registered strategies.
    """
    if name not in _REGISTRY:
        raise ValueError(f"strategy={name!r}: allowed {strategy_names()}")
    return _REGISTRY[name]


def make_strategy(name: str, policy: PolicyFn | None = None) -> Strategy:
    """An instance of the strategy registered as ``name`` (``policy`` where it needs one)."""
    return strategy_class(name)(policy)


@register_strategy("single")
class Single(Strategy):
    """One press per location."""

    def max_attempts(self, t_max: int) -> int:
        """Always one."""
        return 1


@register_strategy("retry")
class Retry(Strategy):
    """Re-press the same pose while q̂ < τq."""


@register_strategy("position")
class Position(Strategy):
    """Apply Δû's position part (x, y, z)."""

    applied: ClassVar[int] = 3


@register_strategy("full")
class Full(Strategy):
    """Apply Δû's position and orientation (x, y, z, roll, pitch; yaw is never corrected)."""

    applied: ClassVar[int] = 5


@register_strategy("oracle")
class Oracle(Full):
    """The twin's upper bound: the inspector's verdict and the true correction from the achieved pose."""

    needs_policy: ClassVar[bool] = False

    def assess(self, world: TwinWorld, press: PressResult, loc: Location) -> tuple[float, np.ndarray]:
        """q̂ = 1 for an acceptable image, else 0; Δû = ideal − achieved (true poses)."""
        insp = world.inspect(press, loc.plate, loc.line, loc.ideal_T_PS)
        return (1.0 if insp.acceptable else 0.0), pose_delta(matrix_to_pose(press.T_BS_true), loc.u_true_ideal)
