"""Closed-loop Braille reading in the twin (paper Algorithm 1) with the learned policy.

Per line: K trajectory locations at a fixed step on the *nominal* plate. At each location up to
``t_max`` attempts: press, evaluate the image with the policy, accept when ``q̂ ≥ τq``; otherwise apply
the strategy's correction, bounded to the safety range, and press again. If nothing is accepted the
attempt with the highest q̂ is retained and the location is marked unsuccessful.

Each location's command also carries that location's press disturbance (not a choice of the reader):
the line's K disturbances are drawn up front from their own stream
(:func:`twin.perturbation.sample_line_disturbances`, correlated along the line when
``press.correlation_length_mm > 0``), so every strategy meets the same disturbances at the same
locations, whatever number of presses it makes. What the next location inherits is the reader's own
part of the accepted contact: the corrections applied so far (the accepted pose minus this location's
first command, added to what was inherited). The disturbance itself is not passed on, but a correction
that compensated it is: that helps the next location as far as neighbouring disturbances are alike
(the plate's placement error; a correlation length), and misleads it where they are independent.
So ``single`` and ``retry`` never change their commands: ``single``'s presses do not depend on the
policy at all, ``retry``'s only through when it stops.

Strategies: ``single`` (one press), ``retry`` (re-press the same pose), ``position`` (apply only the
position part of Δû), ``full`` (position and orientation), ``oracle`` (the true correction from the
achieved pose to the ideal one: the upper bound the twin allows).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import torch

from learn.data import preprocess
from learn.model import MultiHeadPolicy
from plates.layout import Plate
from twin.contact import ContactConfig, ideal_T_PS, nominal_trajectory, perturbed_pose
from twin.inspector import Inspection, Inspector
from twin.kinematics import invert, matrix_to_pose, pose_delta
from twin.perturbation import sample_line_disturbances
from twin.world import IKError, PressResult, TwinWorld, UnsafeContactError

STRATEGIES = ("single", "retry", "position", "full", "oracle")
COMPONENT_INDEX = {"x_mm": 0, "y_mm": 1, "z_mm": 2, "roll_deg": 3, "pitch_deg": 4, "yaw_deg": 5}


@dataclass
class ReadConfig:
    """Closed-loop constants (paper: τq = 0.80, Tmax = 3)."""

    tau_q: float = 0.8
    t_max: int = 3
    max_step_mm: float = 1.5
    max_step_deg: float = 1.5

    def __post_init__(self) -> None:
        if not 0 < self.tau_q < 1 or not 1 <= self.t_max <= 20:
            raise ValueError(f"read: need 0 < tau_q < 1 and 1 <= t_max <= 20; got {self.tau_q}, {self.t_max}")


class Policy:
    """A trained checkpoint wrapped for the loop: image → (q̂, Δû in mm/deg over 6 components)."""

    def __init__(self, ck: dict, device: str = "cpu"):
        self.components = list(ck["components"])
        self.input_size = tuple(ck["input_size"])
        self.s = np.asarray(ck["s"], np.float32)
        self.device = torch.device(device)
        self.model = MultiHeadPolicy(len(self.components), pretrained=None).to(self.device).eval()
        self.model.load_state_dict(ck["model"])

    def __call__(self, image: np.ndarray) -> tuple[float, np.ndarray]:
        """``(q̂, Δû (6,) mm/deg)`` for one tactile image."""
        with torch.no_grad():
            x = torch.from_numpy(preprocess(image, self.input_size))[None].to(self.device)
            q_logit, pred = self.model(x)
        du = np.zeros(6)
        for k, c in enumerate(self.components):
            du[COMPONENT_INDEX[c]] = float(pred[0, k]) * self.s[k]
        return float(torch.sigmoid(q_logit[0])), du


@dataclass
class Retained:
    """What a location keeps."""

    line: int
    location: int
    image: np.ndarray
    T_BS_measured: np.ndarray
    T_PS_true: np.ndarray
    q_hat: float
    accepted: bool
    attempts: int
    inspection: Inspection


@dataclass
class LineReading:
    """The retained set D of one line."""

    plate_id: str
    line: int
    retained: list[Retained] = field(default_factory=list)


def _bounded(step: np.ndarray, cfg: ReadConfig) -> np.ndarray:
    lim = np.array([cfg.max_step_mm] * 3 + [cfg.max_step_deg] * 3)
    return np.clip(step, -lim, lim)


def read_line(world: TwinWorld, plate: Plate, line: int, strategy: str, policy: Policy | None,
              inspector: Inspector, contact: ContactConfig, cfg: ReadConfig,
              rng: np.random.Generator) -> LineReading:
    """Scan one line with a strategy; returns the retained set.

    ``rng`` draws the line's press disturbances only (the robot's own noise uses ``world.rng``).
    """
    if strategy not in STRATEGIES:
        raise ValueError(f"strategy={strategy!r}: allowed {list(STRATEGIES)}")
    if strategy != "oracle" and policy is None:
        raise ValueError(f"strategy={strategy!r} needs a policy checkpoint")
    out = LineReading(plate.plate_id, line)
    offset = np.zeros(6)  # inherited: the corrections of the accepted contacts so far (B's pose coordinates)
    xs = nominal_trajectory(plate, line, contact)
    disturbances = sample_line_disturbances(world.perturbation, rng, xs)
    for k in range(len(xs)):
        ideal_P = ideal_T_PS(plate, line, k, contact)
        u_nominal = matrix_to_pose(world.T_BP_nominal @ ideal_P)
        u_true_ideal = matrix_to_pose(world.T_BP_actual @ ideal_P)
        u = perturbed_pose(u_nominal + offset, world.T_BP_nominal, disturbances[k])
        u_first = u.copy()
        tries: list[tuple[float, PressResult, np.ndarray]] = []
        accepted = False
        t_max = 1 if strategy == "single" else cfg.t_max
        for _t in range(t_max):
            try:
                res = world.press(u)  # checks the safety envelope before any motion
            except (UnsafeContactError, IKError):
                break
            if strategy == "oracle":
                insp = inspector.inspect(res.frame.image, plate, res.T_PS_true, line, ideal_P)
                q_hat, du = (1.0 if insp.acceptable else 0.0), pose_delta(matrix_to_pose(res.T_BS_true), u_true_ideal)
            else:
                q_hat, du = policy(res.frame.image)
            tries.append((q_hat, res, u.copy()))
            if q_hat >= cfg.tau_q:
                accepted = True
                break
            step = np.zeros(6)
            if strategy == "position":
                step[:3] = du[:3]
            elif strategy in ("full", "oracle"):
                step[:5] = du[:5]
            u = u + _bounded(step, cfg)
        if not tries:
            continue
        best = max(range(len(tries)), key=lambda i: tries[i][0]) if not accepted else len(tries) - 1
        q_hat, res, u_kept = tries[best]
        if accepted:
            offset = offset + pose_delta(u_first, u_kept)
            offset[5] = 0.0
        insp = inspector.inspect(res.frame.image, plate, res.T_PS_true, line, ideal_P)
        out.retained.append(Retained(line, k, res.frame.image, res.T_BS_measured, res.T_PS_true, q_hat, accepted,
                                     len(tries), insp))
    return out


def estimated_T_PS(world: TwinWorld, T_BS_measured: np.ndarray) -> np.ndarray:
    """What the reader knows: the measured sensor pose in the nominal plate frame."""
    return invert(world.T_BP_nominal) @ T_BS_measured
