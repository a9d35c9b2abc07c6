"""The scripted expert: one readable routine that behaves like the paper's human with a teach pendant.

Per location it runs the phases *go to location → press → inspect → adjust → … → accept*:

* **go to location** — the first attempt uses the *nominal* ideal pose of the location (computed
  from the nominal plate pose: the placement error is unknown to the expert) plus the operator's
  own imprecision, a press perturbation drawn from the active profile;
* **press** and **inspect** — the twin presses, the inspector judges the image (the expert's eye);
* **adjust** — after a rejection the expert moves towards the pose that would be ideal on the
  *actual* plate: what it perceives is the error between where the sensor actually is (what the
  image shows, so the robot's own tracking error is included) and that ideal, but like a person it
  perceives it with noise (``perception_noise_mm``/``_deg``), corrects only part of it or occasionally
  overshoots (a gain drawn in ``[gain_min, gain_max]``, or in ``[1, overshoot_gain_max]`` with
  probability ``overshoot_prob``), and jogs in whole pendant steps (``position_step_mm``,
  ``angle_step_deg``); yaw is never touched; a correction that would leave the robot's safety
  envelope is halved (up to three times) before it is commanded;
* **accept** — the first acceptable image ends the group; after ``patience`` rejected attempts the
  expert gives up and the group is returned as *not accepted* (kept apart by the factory).

Failures are typed: a pose the robot refuses (:class:`twin.world.UnsafeContactError` /
:class:`twin.world.IKError`) ends the group as not accepted with the reason recorded.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from plates.layout import Plate
from twin.contact import ContactConfig, ideal_T_PS_at, perturbed_pose
from twin.inspector import Inspection, Inspector
from twin.kinematics import matrix_to_pose, pose_delta
from twin.perturbation import sample_press_perturbation
from twin.world import IKError, PressResult, TwinWorld, UnsafeContactError


@dataclass
class ExpertConfig:
    """How the scripted expert behaves (units in the names)."""

    patience: int = 6
    position_step_mm: float = 0.05
    angle_step_deg: float = 0.05
    gain_min: float = 0.5
    gain_max: float = 0.9
    overshoot_prob: float = 0.1
    overshoot_gain_max: float = 1.35
    perception_noise_mm: float = 0.06
    perception_noise_deg: float = 0.08
    perturb_first_attempt: bool = True

    def __post_init__(self) -> None:
        if not 1 <= self.patience <= 50:
            raise ValueError(f"expert.patience={self.patience}: allowed 1..50 attempts")
        if not 0 < self.position_step_mm <= 2 or not 0 < self.angle_step_deg <= 2:
            raise ValueError(
                f"expert.position_step_mm={self.position_step_mm}, expert.angle_step_deg={self.angle_step_deg}:"
                " allowed 0 < step <= 2")
        if not 0 < self.gain_min <= self.gain_max <= 2 or not 1 <= self.overshoot_gain_max <= 3:
            raise ValueError(
                f"expert gains: need 0 < gain_min ({self.gain_min}) <= gain_max ({self.gain_max}) <= 2 and "
                f"1 <= overshoot_gain_max ({self.overshoot_gain_max}) <= 3")
        if not 0 <= self.overshoot_prob <= 1:
            raise ValueError(f"expert.overshoot_prob={self.overshoot_prob}: allowed 0..1")
        if self.perception_noise_mm < 0 or self.perception_noise_deg < 0:
            raise ValueError("expert.perception_noise_mm/_deg must be >= 0")


@dataclass
class Attempt:
    """One press of a group: what was commanded, what came back, how it was judged."""

    u: np.ndarray
    result: PressResult
    inspection: Inspection


@dataclass
class GroupResult:
    """The attempts at one location; ``accepted`` iff the last attempt was acceptable."""

    plate_id: str
    line: int
    location: int
    x_mm: float
    attempts: list[Attempt] = field(default_factory=list)
    accepted: bool = False
    reason: str = ""

    @property
    def u_star(self) -> np.ndarray:
        """The accepted commanded pose ``u*`` (only for accepted groups)."""
        if not self.accepted:
            raise ValueError(f"group {self.plate_id}/{self.line}/{self.location} was not accepted: no u*")
        return self.attempts[-1].u


def _quantise(delta: np.ndarray, step: np.ndarray) -> np.ndarray:
    return np.round(delta / step) * step


class ScriptedExpert:
    """Collects one demonstration group per call to :meth:`solve`."""

    COMPONENTS = 5  # x, y, z, roll, pitch (yaw is left alone)

    def __init__(self, cfg: ExpertConfig, contact: ContactConfig, inspector: Inspector):
        self.cfg, self.contact, self.inspector = cfg, contact, inspector

    def solve(self, world: TwinWorld, plate: Plate, line: int, location: int, x_mm: float,
              rng: np.random.Generator) -> GroupResult:
        """Demonstrate one location (window centred at ``x_mm`` on ``line``) until accepted or out of patience."""
        cfg = self.cfg
        group = GroupResult(plate.plate_id, line, location, float(x_mm))
        ideal_P = ideal_T_PS_at(plate, line, x_mm, self.contact)
        # go to location: the nominal ideal pose (placement error unknown) plus the operator's imprecision
        u = matrix_to_pose(world.T_BP_nominal @ ideal_P)
        if cfg.perturb_first_attempt:
            u = perturbed_pose(u, world.T_BP_nominal, sample_press_perturbation(world.perturbation, rng))
        u_true_ideal = matrix_to_pose(world.T_BP_actual @ ideal_P)  # what the image lets a person aim for
        first = self._safe(world, u, np.zeros(6))
        if first is None:
            group.reason = f"the first pose {np.round(u, 3).tolist()} is outside the safety envelope"
            return group
        u = first
        steps = np.array([cfg.position_step_mm] * 3 + [cfg.angle_step_deg] * 2)
        for _ in range(cfg.patience):
            # press
            try:
                result = world.press(u)
            except (UnsafeContactError, IKError) as exc:
                group.reason = f"{type(exc).__name__}: {exc}"
                return group
            # inspect
            verdict = self.inspector.inspect(result.frame.image, plate, result.T_PS_true, line, ideal_P)
            group.attempts.append(Attempt(u=u.copy(), result=result, inspection=verdict))
            # accept
            if verdict.acceptable:
                group.accepted = True
                return group
            # adjust: perceived error (achieved pose → ideal), partial or overshooting correction, whole steps
            error = pose_delta(matrix_to_pose(result.T_BS_true), u_true_ideal)[: self.COMPONENTS]
            noise = rng.standard_normal(self.COMPONENTS) * np.array(
                [cfg.perception_noise_mm] * 3 + [cfg.perception_noise_deg] * 2)
            if rng.random() < cfg.overshoot_prob:
                gain = rng.uniform(1.0, cfg.overshoot_gain_max, self.COMPONENTS)
            else:
                gain = rng.uniform(cfg.gain_min, cfg.gain_max, self.COMPONENTS)
            move = _quantise(gain * (error + noise), steps)
            if not np.any(move):  # a person always moves the jog by at least one step after a rejection
                k = int(np.argmax(np.abs(error) / steps))
                move[k] = np.sign(error[k]) * steps[k] if error[k] else steps[k]
            full = np.zeros(6)
            full[: self.COMPONENTS] = move
            u = self._safe(world, u, full, steps)
            if u is None:
                group.reason = "every correction towards the ideal pose left the safety envelope"
                return group
        group.reason = f"not accepted within expert.patience={cfg.patience} attempts"
        return group

    def _safe(self, world: TwinWorld, u: np.ndarray, move: np.ndarray,
              steps: np.ndarray | None = None) -> np.ndarray | None:
        """``u + move``, with the move halved (in whole steps) until the pose is safe; ``None`` if never."""
        for _ in range(4):
            candidate = u + move
            try:
                world.check_safety(candidate)
                return candidate
            except UnsafeContactError:
                move = move / 2 if steps is None else np.concatenate(
                    [_quantise(move[: self.COMPONENTS] / 2, steps), move[self.COMPONENTS :]])
        return None
