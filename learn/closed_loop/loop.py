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

What a strategy decides (how many presses, q̂ and Δû of a press, which part of Δû is applied) is
its object's (:mod:`learn.closed_loop.strategies`); the loop is the same for all of them.

**Presses.** A press in the loop is a function of its line's robot stream, its location k, its
attempt t and its command only: its robot noise (repeatability, camera noise window, encoder noise)
comes from its own stream ``default_rng([*robot_seed, k, t])`` and the arm starts it from its rest
pose (the IK's seed; the arm's path between contacts is not simulated, so where the last press left
the joints only moved the solution within the null space of the redundant arm, ≈ 1e-3 rad). So two
strategies that command the same pose at the same attempt of the same location meet the same contact
— common random numbers: ``single``'s presses are ``retry``'s first presses, and every strategy's
first press at a location is the same until a correction has moved its commands. :class:`Presses`
presses each such press once for every reader in the world (and the policy judges its image once).

**Lockstep.** Algorithm 1 for a line is written once, as a generator (:func:`line_reader`) that
presses and then *yields* the press to be judged, receiving ``(q̂, Δû)`` back. :func:`read_line`
drives one line; :func:`read_lines` drives many lines (of many plates and strategies) in lockstep,
judging each round's pending presses with one batched policy call (whole batches; a line whose press
is left over waits a round for the others' next presses). A line's state between its steps
is its own (the disturbance stream inside the generator; the corrections inherited), so a line's
presses do not depend on which lines are read beside it. The policy evaluates images in fixed-size,
zero-padded batches (:meth:`learn.closed_loop.policy.Policy.batch`), whose per-image result does not
depend on the batch's other images; hence batched, shared and line-by-line reading give the same
retained sets bit for bit (tested).
"""

from __future__ import annotations

from collections.abc import Callable, Generator, Sequence
from dataclasses import dataclass, field, replace

import numpy as np

from learn.closed_loop.strategies import Location, Strategy, judge
from plates.layout import Plate
from twin.contact import ideal_T_PS, nominal_trajectory, perturbed_pose
from twin.inspector import Inspection
from twin.kinematics import invert, matrix_to_pose, pose_delta
from twin.perturbation import sample_line_disturbances
from twin.world import IKError, PressResult, TwinWorld, UnsafeContactError


@dataclass
class ReadConfig:
    """Closed-loop constants (paper: τq = 0.80, Tmax = 3); the step bounds are the safety range per press."""

    tau_q: float = 0.8
    t_max: int = 3
    max_step_mm: float = 1.5
    max_step_deg: float = 1.5
    batch_size: int = 8  # the policy's fixed evaluation batch (zero-padded; see learn.closed_loop.policy)

    def __post_init__(self) -> None:
        if not 0 < self.tau_q < 1 or not 1 <= self.t_max <= 20:
            raise ValueError(f"read: need 0 < tau_q < 1 and 1 <= t_max <= 20; got {self.tau_q}, {self.t_max}")
        if not 1 <= self.batch_size <= 1024:
            raise ValueError(f"read.batch_size={self.batch_size}: need 1..1024")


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


@dataclass
class Query:
    """A press the loop wants judged, and what the strategy needs to judge it."""

    world: TwinWorld
    press: PressResult
    loc: Location


Answer = tuple[float, np.ndarray]  # (q̂, Δû (6,) mm/deg)


PressFn = Callable[[int, int, np.ndarray], PressResult]  # (location k, attempt t, command u) → the press


def _kept(res: PressResult) -> PressResult:
    """A press as the loop keeps it: its frame's image without the maps it was rendered from.

    The readers, the inspector and the retained sets look at the image and the poses alone; the gel's
    depth, the raw grey image and the penetration's tiles (≈ 1.5 MB of the 1.8 MB a frame holds) are
    let go at once (``None``) instead of staying with the press for as long as its line's slowest
    reader needs it (≈ 0.5 GB a worker at the reading's peak).
    """
    f = res.frame
    return replace(res, frame=replace(f, depth_mm=None, raw_gray=None, penetration_tiles=None))


class Presses:
    """The closed loop's presses in one world: each a function of (line stream, k, t, command), pressed once.

    :meth:`reader` gives a line's press function. A press seeds its robot noise with
    ``default_rng([*robot_seed, k, t])`` and starts from the arm's rest pose (see the module docstring),
    so an equal request from another reader of the same line gets the same result — the same
    :class:`PressResult` object, or the same error raised again. A result is kept until every reader
    of its line has moved past its location, and with it its judgments (:meth:`judgment`,
    :meth:`remember`: a reader that lags behind another gets the verdict the other got, without the
    policy seeing the image again). ``asked`` and ``pressed`` count the requests and the presses
    made, ``judged`` the judgments remembered (each press judged once per judge).
    """

    COUNTERS = ("asked", "pressed", "judged")

    def __init__(self, world: TwinWorld):
        self.world = world
        self.asked = 0
        self.pressed = 0
        self.judged = 0
        self._kept: dict[tuple[int, ...], dict[tuple[int, int, bytes], PressResult | Exception]] = {}
        self._at: dict[tuple[int, ...], dict[int, float]] = {}  # each reader's location on its line
        self._verdicts: dict[int, dict[tuple, Answer]] = {}  # id of a kept result → its judgments by judge

    def judgment(self, result: PressResult, judge_key: tuple) -> Answer | None:
        """The ``(q̂, Δû)`` that ``judge_key``'s judge gave ``result`` (a kept press of this world), if any."""
        got = self._verdicts.get(id(result), {}).get(judge_key)
        return None if got is None else (got[0], got[1].copy())

    def remember(self, result: PressResult, judge_key: tuple, answer: Answer) -> None:
        """Keep ``answer`` as ``judge_key``'s judgment of ``result`` for as long as the press is kept."""
        if id(result) in self._verdicts:  # a kept result (the key cannot outlive the object: both go together)
            self._verdicts[id(result)][judge_key] = (answer[0], answer[1].copy())
            self.judged += 1

    def _forget(self, kept: dict, oldest: float) -> None:
        for key in [key for key in kept if key[0] < oldest]:
            self._verdicts.pop(id(kept.pop(key)), None)

    def reader(self, robot_seed: Sequence[int]) -> tuple[PressFn, Callable[[], None]]:
        """``(press, done)`` for one reader of the line whose robot stream is ``robot_seed``.

        ``press(k, t, u)`` is attempt t at location k with command u; call ``done()`` when the reader
        has finished its line (so that what only it still needed is let go).
        """
        stream = tuple(int(v) for v in robot_seed)
        at = self._at.setdefault(stream, {})
        kept = self._kept.setdefault(stream, {})
        me = len(at)
        at[me] = 0

        def press(k: int, t: int, u: np.ndarray) -> PressResult:
            self.asked += 1
            if k > at[me]:
                at[me] = k
                self._forget(kept, min(at.values()))
            key = (int(k), int(t), np.asarray(u, dtype=float).tobytes())
            if key not in kept:
                self.world.rng = np.random.default_rng([*stream, k, t])
                self.world.reset_robot()
                try:
                    kept[key] = _kept(self.world.press(u))
                    self._verdicts[id(kept[key])] = {}
                except (UnsafeContactError, IKError) as err:
                    kept[key] = err
                self.pressed += 1
            got = kept[key]
            if isinstance(got, Exception):
                raise got
            return got

        def done() -> None:
            at[me] = float("inf")
            self._forget(kept, min(at.values()))

        return press, done


def line_reader(world: TwinWorld, plate: Plate, line: int, strategy: Strategy, cfg: ReadConfig,
                rng: np.random.Generator, press: PressFn) -> Generator[Query, Answer, LineReading]:
    """Algorithm 1 for one line, as a generator; its value (``StopIteration.value``) is the retained set.

    It yields each press as a :class:`Query` and is sent that press's ``(q̂, Δû)``. ``rng`` draws the
    line's press disturbances only; ``press(k, t, u)`` presses attempt t at location k with command u
    (a :meth:`Presses.reader`: the robot's noise is the press's own); the trajectory is
    ``world.window``'s, the ideal contact ``world.contact``'s.
    """
    out = LineReading(plate.plate_id, line)
    offset = np.zeros(6)  # inherited: the corrections of the accepted contacts so far (B's pose coordinates)
    xs = nominal_trajectory(plate, line, world.window)
    disturbances = sample_line_disturbances(world.perturbation, rng, xs)
    t_max = strategy.max_attempts(cfg.t_max)
    for k in range(len(xs)):
        ideal_P = ideal_T_PS(plate, line, k, world.contact, world.window)
        u_nominal = matrix_to_pose(world.T_BP_nominal @ ideal_P)
        loc = Location(plate, line, k, ideal_P, matrix_to_pose(world.T_BP_actual @ ideal_P))
        u = perturbed_pose(u_nominal + offset, world.T_BP_nominal, disturbances[k])
        u_first = u.copy()
        tries: list[tuple[float, PressResult, np.ndarray]] = []
        accepted = False
        for t in range(t_max):
            try:
                res = press(k, t, u)  # checks the safety envelope before any motion
            except (UnsafeContactError, IKError):
                break
            q_hat, du = yield Query(world, res, loc)
            tries.append((q_hat, res, u.copy()))
            if q_hat >= cfg.tau_q:
                accepted = True
                break
            u = u + _bounded(strategy.step(du), cfg)
        if not tries:
            continue
        best = max(range(len(tries)), key=lambda i: tries[i][0]) if not accepted else len(tries) - 1
        q_hat, res, u_kept = tries[best]
        if accepted:
            offset = offset + pose_delta(u_first, u_kept)
            offset[5] = 0.0
        insp = world.inspect(res, plate, line, ideal_P)  # once per press, whichever readers keep it
        out.retained.append(Retained(line, k, res.frame.image, res.T_BS_measured, res.T_PS_true, q_hat, accepted,
                                     len(tries), insp))
    return out


def read_line(world: TwinWorld, plate: Plate, line: int, strategy: Strategy, cfg: ReadConfig,
              rng: np.random.Generator, robot_seed: Sequence[int]) -> LineReading:
    """Scan one line with a strategy, press by press; returns the retained set (see :func:`line_reader`).

    ``rng`` draws the line's disturbances; ``robot_seed`` keys its presses' robot noise (:class:`Presses`).
    """
    press, _done = Presses(world).reader(robot_seed)
    gen = line_reader(world, plate, line, strategy, cfg, rng, press)
    try:
        query = next(gen)
        while True:
            query = gen.send(judge(strategy, [query])[0])
    except StopIteration as stop:
        return stop.value


@dataclass
class LineJob:
    """One line to read in lockstep: its world (with the plate placed), strategy, and its own streams."""

    world: TwinWorld
    plate: Plate
    line: int
    strategy: Strategy
    robot_seed: Sequence[int]  # keys each press's robot noise (:class:`Presses`)
    disturbance_rng: np.random.Generator
    reading: LineReading | None = None  # set when the line is done


def read_lines(jobs: Sequence[LineJob], cfg: ReadConfig, on_done=None) -> dict[int, Presses]:
    """Read every job's line in lockstep; fills ``job.reading``; returns each world's :class:`Presses`.

    Each round advances every line that has its answer by one press; the pending presses are then
    judged, grouped by strategy class and policy (:func:`learn.closed_loop.strategies.judge`), so a
    policy gets one call per round, and a press that several lines share (:class:`Presses`) once.
    A policy with a fixed evaluation batch (``batch_size``) is given whole batches only, oldest
    presses first, while other lines can go on meanwhile: what is left over waits for the next
    round's presses instead of being padded with blank images (only a round in which nothing else
    could move judges a partial batch). A line only waits; what it presses does not change.
    ``on_done(job)`` is called as each line finishes. The result is keyed by ``id(world)``.
    """
    presses: dict[int, Presses] = {}
    gens, answers, finish = {}, {}, {}
    for i, job in enumerate(jobs):
        shared = presses.setdefault(id(job.world), Presses(job.world))
        press, finish[i] = shared.reader(job.robot_seed)
        gens[i] = line_reader(job.world, job.plate, job.line, job.strategy, cfg, job.disturbance_rng, press)
        answers[i] = None  # send(None) starts a generator
    pending: dict[int, Query] = {}  # the lines waiting for their press's judgment, the longest waiting first
    while gens:
        for i, gen in list(gens.items()):
            if i not in answers:
                continue
            try:
                pending[i] = gen.send(answers.pop(i))
            except StopIteration as stop:
                jobs[i].reading = stop.value
                del gens[i]
                finish[i]()
                if on_done is not None:
                    on_done(jobs[i])
        groups: dict[tuple, list[int]] = {}
        for i in pending:
            groups.setdefault(jobs[i].strategy.batch_key(), []).append(i)
        todo: dict[tuple, tuple[list[int], dict[int, int], list[int], int]] = {}
        for key, idx in groups.items():
            first: dict[int, int] = {}  # a shared press is judged once, in this round or an earlier one
            for i in idx:
                got = presses[id(jobs[i].world)].judgment(pending[i].press, key)
                if got is not None:
                    answers[i] = got
                else:
                    first.setdefault(id(pending[i].press), i)
            unique = list(first.values())
            todo[key] = (idx, first, unique, _whole_batches(jobs[unique[0]].strategy, len(unique)) if unique else 0)
        if not answers and not any(n for *_, n in todo.values()):  # nothing else moves: partial batches
            todo = {key: (idx, first, unique, len(unique)) for key, (idx, first, unique, _) in todo.items()}
        for key, (idx, first, unique, n) in todo.items():
            unique = unique[:n]
            if unique:
                for i, a in zip(unique, judge(jobs[unique[0]].strategy, [pending[i] for i in unique]), strict=True):
                    answers[i] = a
                    presses[id(jobs[i].world)].remember(pending[i].press, key, a)
            for i in idx:
                if i not in answers and first[id(pending[i].press)] in answers:
                    q_hat, du = answers[first[id(pending[i].press)]]
                    answers[i] = (q_hat, du.copy())
        for i in answers:
            pending.pop(i, None)
    return presses


def _whole_batches(strategy: Strategy, n: int) -> int:
    """How many of ``n`` presses to give ``strategy``'s judge now: whole batches of a fixed-batch policy, else all."""
    size = getattr(strategy.policy, "batch_size", None) if strategy.judged_by_policy else None
    return n if not size or size <= 1 else n - n % int(size)


def estimated_T_PS(world: TwinWorld, T_BS_measured: np.ndarray) -> np.ndarray:
    """What the reader knows: the measured sensor pose in the nominal plate frame."""
    return invert(world.T_BP_nominal) @ T_BS_measured
