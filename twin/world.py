"""The PyBullet adapter: an xArm7 with the tactile sensor, a table and a Braille plate.

This is the only module that talks to PyBullet. One client per :class:`TwinWorld`, in ``DIRECT``
mode, every call with its ``physicsClientId``; :meth:`TwinWorld.close` disconnects (use it as a
context manager). PyBullet works in metres and radians: conversions happen here and nowhere else;
everything outside speaks mm and degrees.

A press (:meth:`TwinWorld.press`):

1. **check** the commanded pose against the safety envelope relative to the *nominal* plate pose
   (the only one the robot knows): indentation, tilt and the clearance of the rigid sensor housing
   — an unsafe pose raises :class:`UnsafeContactError` before any motion;
2. **plan**: the achieved target is the commanded pose plus the robot's repeatability error;
   inverse kinematics (PyBullet's damped least squares, refined from its own solution) for the
   approach pose above it and for the contact pose; the residual is checked with our own forward
   kinematics (≤ ``ik_tolerance_mm``) and the joint limits by us — failures raise :class:`IKError`;
3. **transit** to the approach configuration (not simulated: the free-space motion between
   locations is not what the twin studies), then **descend** under position control along a
   joint-space ramp while stepping the simulation, and **settle** until the joints are still;
4. **comply** (when ``perturbation.robot.joint_stiffness_nm_per_rad`` is set): the gel pushes back on
   the sensor with the contact force F at its centre of pressure; each joint's gear twists by
   Δq = K⁻¹Jᵀw under that wrench, which moves the sensor back and sideways and lowers F. The
   equilibrium F = F_gel(pose(F)) is found by regula falsi on the contact alone
   (:meth:`twin.sensor.TactileSensor.contact_force`, to 3 %); the frame is rendered at the deflected pose;
5. **capture**: the true sensor pose from the simulated link state (deflected, if the arm complies)
   gives the tactile frame; the *measured* pose ``T_BS`` is the forward kinematics of the measured
   joint angles plus encoder noise, as the real robot would report it — motor-side encoders read the
   joints before the gears' twist (``output_encoders: false``), so the measured pose misses it;
6. **retract** to the approach configuration.

The plate is a static compound body: its base slab (a box) and one sphere of radius R per dot,
centred ``R − h`` below the base's top face, so the part above the slab is exactly the dot's cap
(the "dots as primitives" option, cheaper and exact compared with a triangle mesh).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from importlib import resources

import numpy as np
import pybullet as pb
from scipy.spatial.transform import Rotation

from plates.heightmap import HeightMap
from plates.layout import Plate
from plates.window import SensingWindow
from twin.contact import ContactConfig, contact_depth_and_tilt, ideal_T_PS, nominal_trajectory
from twin.fabrication import printed
from twin.inspector import Inspection, Inspector, InspectorConfig
from twin.kinematics import (
    JOINT_EFFORT_NM,
    JOINT_LIMITS_RAD,
    forward_kinematics,
    invert,
    jacobian,
    matrix_to_pose,
    pose_to_matrix,
    rotation_of,
    within_limits,
)
from twin.perturbation import PerturbationConfig, sample_repeatability
from twin.sensor import SensorConfig, TactileFrame, TactileSensor

URDF = "xarm7_tactile.urdf"
N_JOINTS = 7
TCP_LINK = 9  # link index of "sensor_tcp" in the URDF
FLANGE_TO_TCP_MM = 34.0  # adapter 12 mm + sensor body 22 mm, along the flange z axis
HOUSING_HALF_MM = (26.4, 13.5)  # G1-WS housing 52.8 × 27 mm
HOUSING_SETBACK_MM = 1.5  # rigid housing face behind the gel surface


class IKError(RuntimeError):
    """No joint configuration reaches the pose within tolerance and joint limits."""


class UnsafeContactError(RuntimeError):
    """The commanded contact is outside the safety envelope."""


@dataclass
class WorldConfig:
    """Simulation and placement parameters (mm, s)."""

    time_step_s: float = 1.0 / 240.0
    plate_centre_mm: list[float] = field(default_factory=lambda: [420.0, 0.0])  # nominal plate centre in B
    table_top_mm: float = 0.0
    descent_speed_mm_s: float = 30.0
    settle_steps_max: int = 60
    settle_tolerance_rad: float = 2e-5
    ik_tolerance_mm: float = 0.05
    ik_max_iterations: int = 200
    ik_refinements: int = 4
    position_gain: float = 0.3
    rest_pose_rad: list[float] = field(default_factory=lambda: [0.0, 0.25, 0.0, 0.9, 0.0, 0.65, 0.0])
    housing_clearance_mm: float = 0.2

    def __post_init__(self) -> None:
        if not 1e-4 <= self.time_step_s <= 0.05:
            raise ValueError(f"world.time_step_s={self.time_step_s}: allowed 1e-4..0.05")
        if not 0 < self.descent_speed_mm_s <= 500:
            raise ValueError(f"world.descent_speed_mm_s={self.descent_speed_mm_s}: allowed 0 < v <= 500")
        if not 0 < self.ik_tolerance_mm <= 1:
            raise ValueError(f"world.ik_tolerance_mm={self.ik_tolerance_mm}: allowed 0 < value <= 1")
        if len(self.rest_pose_rad) != N_JOINTS or not all(within_limits(np.array(self.rest_pose_rad))):
            raise ValueError(f"world.rest_pose_rad={self.rest_pose_rad}: 7 angles inside the joint limits")
        if len(self.plate_centre_mm) != 2:
            raise ValueError(f"world.plate_centre_mm={self.plate_centre_mm}: expected [x, y]")


@dataclass(frozen=True)
class PressResult:
    """Everything one press produced.

    Attributes:
        u_commanded: the commanded contact pose (6; mm, deg).
        T_BS_true: simulated sensor pose at capture (4 × 4, mm).
        T_BS_measured: forward kinematics of the measured joints with encoder noise (4 × 4, mm).
        T_PS_true: sensor pose in the actual plate frame (what the image shows).
        q_measured: measured joint angles with encoder noise (7, rad).
        frame: the tactile frame.
        ik_residual_mm: position residual of the contact IK solution.
        steps: simulation steps of the descent and settling.
        inspections: the inspector's verdicts on this press's image, kept by :meth:`TwinWorld.inspect`.
    """

    u_commanded: np.ndarray
    T_BS_true: np.ndarray
    T_BS_measured: np.ndarray
    T_PS_true: np.ndarray
    q_measured: np.ndarray
    frame: TactileFrame
    ik_residual_mm: float
    steps: int
    inspections: dict = field(default_factory=dict, repr=False, compare=False)

    @property
    def u_measured(self) -> np.ndarray:
        """Measured pose as ``u`` (mm, deg)."""
        return matrix_to_pose(self.T_BS_measured)


def _to_pb(T: np.ndarray) -> tuple[list[float], list[float]]:
    """4 × 4 (mm) → PyBullet position (m) and quaternion (x, y, z, w)."""
    return (T[:3, 3] / 1000.0).tolist(), rotation_of(T[:3, :3]).as_quat().tolist()


def _from_pb(pos, orn) -> np.ndarray:
    """PyBullet position (m) and quaternion (x, y, z, w) → 4 × 4 (mm)."""
    T = np.eye(4)
    T[:3, :3] = Rotation.from_quat(orn).as_matrix()
    T[:3, 3] = np.asarray(pos) * 1000.0
    return T


T_FLANGE_S = np.eye(4)
T_FLANGE_S[2, 3] = FLANGE_TO_TCP_MM


class TwinWorld:
    """One simulated cell: robot, table, sensor and (after :meth:`place_plate`) a plate."""

    def __init__(self, world: WorldConfig | None = None, sensor: SensorConfig | None = None,
                 contact: ContactConfig | None = None, perturbation: PerturbationConfig | None = None,
                 rng: np.random.Generator | None = None, noise_seed: int = 0, window: SensingWindow | None = None,
                 inspector: InspectorConfig | None = None):
        self.cfg = world or WorldConfig()
        self.contact = contact or ContactConfig()
        self.window = window or SensingWindow()
        self.perturbation = perturbation or PerturbationConfig()
        self.rng = rng if rng is not None else np.random.default_rng(0)
        self.sensor = TactileSensor(sensor, self.window, noise_seed=noise_seed)
        # labels this world's images: same resolution and window as the sensor
        self.inspector = Inspector(inspector, self.sensor.cfg.width_px, self.sensor.cfg.height_px,
                                   self.window.width_mm, self.window.height_mm)
        self.client = pb.connect(pb.DIRECT)
        try:
            self._build()
        except Exception:
            self.close()
            raise
        self.plate: Plate | None = None
        self.heightmap: HeightMap | None = None
        self.plate_body: int | None = None
        self.T_BP_nominal: np.ndarray | None = None
        self.T_BP_actual: np.ndarray | None = None
        self.taught_depth_mm = 0.0  # how much deeper than commanded the taught tool drives (place_plate)
        self._taught: dict[str, float] = {}  # per plate id

    # -- construction ---------------------------------------------------------------------------
    def _build(self) -> None:
        c = self.client
        pb.setGravity(0, 0, -9.81, physicsClientId=c)
        pb.setTimeStep(self.cfg.time_step_s, physicsClientId=c)
        table = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.6, 0.6, 0.02], physicsClientId=c)
        self.table = pb.createMultiBody(0, table, basePosition=[0.3, 0, self.cfg.table_top_mm / 1000 - 0.02],
                                        physicsClientId=c)
        with resources.as_file(resources.files("twin").joinpath("assets", URDF)) as path:
            self.robot = pb.loadURDF(str(path), basePosition=[0, 0, self.cfg.table_top_mm / 1000],
                                     useFixedBase=True, flags=pb.URDF_USE_INERTIA_FROM_FILE, physicsClientId=c)
        self._set_joints(np.array(self.cfg.rest_pose_rad))

    def close(self) -> None:
        """Disconnect the PyBullet client (idempotent)."""
        if getattr(self, "client", None) is not None:
            try:
                pb.disconnect(physicsClientId=self.client)
            finally:
                self.client = None

    def __enter__(self) -> TwinWorld:
        return self

    def __exit__(self, *exc) -> None:
        self.close()

    # -- plate ----------------------------------------------------------------------------------
    def nominal_plate_pose(self, plate: Plate) -> np.ndarray:
        """Where the plate is meant to lie: centred at ``world.plate_centre_mm``, lines along +x_B.

        P's x runs along +x_B, its z into the table (−z_B), so y_P = −y_B; the base's top face lies
        ``base_thickness`` above the table.
        """
        x0, y0, x1, y1 = plate.bounds_mm
        T = np.eye(4)
        T[:3, :3] = np.diag([1.0, -1.0, -1.0])
        cx, cy = self.cfg.plate_centre_mm
        T[:3, 3] = [cx - (x0 + x1) / 2, cy + (y0 + y1) / 2, self.cfg.table_top_mm + plate.geometry.base_thickness_mm]
        return T

    def place_plate(self, plate: Plate, heightmap: HeightMap, T_err: np.ndarray | None = None) -> np.ndarray:
        """Put a plate on the table at its nominal pose ⊕ ``T_err``; returns the actual ``T_BP``."""
        c = self.client
        if self.plate_body is not None:
            pb.removeBody(self.plate_body, physicsClientId=c)
            self.plate_body = None
        g = plate.geometry
        x0, y0, x1, y1 = plate.bounds_mm
        t = g.base_thickness_mm
        R, h = g.sphere_radius_mm, g.dot_height_mm
        centres = plate.dot_centres()
        shapes = [pb.GEOM_BOX] + [pb.GEOM_SPHERE] * len(centres)
        half = [[(x1 - x0) / 2000, (y1 - y0) / 2000, t / 2000]] + [[0, 0, 0]] * len(centres)
        radii = [0.0] + [R / 1000] * len(centres)
        pos = [[(x0 + x1) / 2000, (y0 + y1) / 2000, t / 2000]] + [[x / 1000, y / 1000, (R - h) / 1000]
                                                                 for x, y in centres]
        shape = pb.createCollisionShapeArray(shapes, radii=radii, halfExtents=half, collisionFramePositions=pos,
                                             physicsClientId=c)
        self.T_BP_nominal = self.nominal_plate_pose(plate)
        self.T_BP_actual = self.T_BP_nominal @ (np.eye(4) if T_err is None else T_err)
        p, q = _to_pb(self.T_BP_actual)
        self.plate_body = pb.createMultiBody(0, shape, basePosition=p, baseOrientation=q, physicsClientId=c)
        # the plate as printed (twin.fabrication): the design itself unless perturbation.plate departs from it
        self.plate, self.heightmap = plate, printed(plate, heightmap, self.perturbation.plate)
        robot = self.perturbation.robot
        self.taught_depth_mm = self._teach_depth() if robot.joint_stiffness_nm_per_rad and robot.teach_depth else 0.0
        self._set_joints(np.array(self.cfg.rest_pose_rad))
        return self.T_BP_actual

    TEACH_TOL_MM = 0.002  # the taught depth's accuracy (a fiftieth of the inspector's ±0.1 mm depth band)

    def _teach_depth(self) -> float:
        """How much deeper than commanded the taught tool drives (mm along z_S): the arm's give at an ideal contact.

        The ideal contact is the one a rigid arm gives at the nominal command (where the inspector's
        acceptance band is centred, ``contact.indentation_ratio``). The operator teaches once per plate
        (as printed, at its nominal placement: the placement error of a later setup is not taught
        away), at the middle location of its first line, by test presses:
        ``d ← d + (depth the rigid arm reaches − depth the compliant arm reaches when commanded d
        deeper)``, each press simulated like :meth:`press` (descent, settling, the arm–gel equilibrium
        of :meth:`comply`), until within ``TEACH_TOL_MM``. Cached per plate.
        """
        key = self.plate.plate_id
        if key not in self._taught:
            xs = nominal_trajectory(self.plate, 0, self.window)
            T_nominal = self.T_BP_nominal @ ideal_T_PS(self.plate, 0, len(xs) // 2, self.contact, self.window)
            z_S = T_nominal[:3, 2]
            self._set_joints(np.array(self.cfg.rest_pose_rad))
            T_ideal = self._reach(T_nominal)[2]  # the rigid arm's contact
            d = 0.0
            for _ in range(8):
                T_cmd = T_nominal.copy()
                T_cmd[:3, 3] += z_S * d
                self._set_joints(np.array(self.cfg.rest_pose_rad))
                _, q, T_BS, _, _ = self._reach(T_cmd)
                _, T_reached = self.comply(q, T_BS, self.T_BP_nominal)
                short = float((T_ideal[:3, 3] - T_reached[:3, 3]) @ z_S)  # > 0: shallower than ideal
                d += short
                if abs(short) <= self.TEACH_TOL_MM:
                    break
            self._taught[key] = d
        return self._taught[key]

    # -- robot helpers --------------------------------------------------------------------------
    def _set_joints(self, q: np.ndarray) -> None:
        for i in range(N_JOINTS):
            pb.resetJointState(self.robot, i, float(q[i]), 0.0, physicsClientId=self.client)

    def reset_robot(self) -> None:
        """Put the arm back at its rest pose (every demonstration group starts from here)."""
        self._set_joints(np.array(self.cfg.rest_pose_rad))

    def set_joint_positions(self, q: np.ndarray) -> None:
        """Put the arm at joint angles ``q`` (7, rad) at rest: the state a press leaves it in."""
        self._set_joints(np.asarray(q, dtype=float))

    def joint_positions(self) -> np.ndarray:
        """Current joint angles (7, rad)."""
        return np.array([s[0] for s in pb.getJointStates(self.robot, range(N_JOINTS), physicsClientId=self.client)])

    def tcp_pose(self) -> np.ndarray:
        """Simulated pose of S in B (4 × 4, mm)."""
        s = pb.getLinkState(self.robot, TCP_LINK, computeForwardKinematics=True, physicsClientId=self.client)
        return _from_pb(s[4], s[5])

    def solve_ik(self, T_BS: np.ndarray) -> tuple[np.ndarray, float]:
        """Joint angles placing S at ``T_BS``; returns ``(q, residual_mm)``.

        Raises:
            IKError: if the residual (position, or 0.05° orientation) exceeds tolerance or a joint
                limit is violated.
        """
        c = self.client
        pos, orn = _to_pb(T_BS)
        q = self.joint_positions()
        # plain calculateInverseKinematics: its null-space variant leaves ≈ 2 mm residuals; limits are checked below
        for _ in range(self.cfg.ik_refinements):
            sol = pb.calculateInverseKinematics(self.robot, TCP_LINK, pos, orn,
                                                maxNumIterations=self.cfg.ik_max_iterations,
                                                residualThreshold=1e-9, physicsClientId=c)
            q = np.array(sol[:N_JOINTS])
            self._set_joints(q)
            err = forward_kinematics(q) @ T_FLANGE_S
            residual = float(np.linalg.norm(err[:3, 3] - T_BS[:3, 3]))
            if residual < self.cfg.ik_tolerance_mm / 10:
                break
        ang = math.degrees(rotation_of(err[:3, :3].T @ T_BS[:3, :3]).magnitude())
        if residual > self.cfg.ik_tolerance_mm or ang > 0.05:
            raise IKError(
                f"pose {np.round(matrix_to_pose(T_BS), 3).tolist()} (mm, deg) not reached: IK residual "
                f"{residual:.4f} mm / {ang:.4f} deg > world.ik_tolerance_mm={self.cfg.ik_tolerance_mm} / 0.05 deg"
            )
        bad = ~within_limits(q)
        if bad.any():
            j = int(np.flatnonzero(bad)[0])
            raise IKError(
                f"pose {np.round(matrix_to_pose(T_BS), 3).tolist()}: joint{j + 1}={q[j]:.4f} rad outside its limits "
                f"[{JOINT_LIMITS_RAD[j, 0]:.4f}, {JOINT_LIMITS_RAD[j, 1]:.4f}]"
            )
        return q, residual

    def check_safety(self, u: np.ndarray) -> None:
        """Raise :class:`UnsafeContactError` if ``u`` leaves the safety envelope (nominal plate)."""
        if self.plate is None or self.T_BP_nominal is None:
            raise RuntimeError("no plate placed: call place_plate() first")
        cc = self.contact
        depth, tilt = contact_depth_and_tilt(u, self.T_BP_nominal, self.plate)
        if depth > cc.max_indentation_mm:
            raise UnsafeContactError(
                f"commanded pose {np.round(u, 3).tolist()}: indentation {depth:.3f} mm below the dot tops exceeds "
                f"contact.max_indentation_mm={cc.max_indentation_mm}")
        if tilt > cc.max_tilt_deg:
            raise UnsafeContactError(
                f"commanded pose {np.round(u, 3).tolist()}: tilt {tilt:.3f} deg from the plate normal exceeds "
                f"contact.max_tilt_deg={cc.max_tilt_deg}")
        # rigid housing corners (S frame, z = −setback) must stay above the dot tops of the nominal plate
        T_PS = invert(self.T_BP_nominal) @ pose_to_matrix(u)
        hx, hy = HOUSING_HALF_MM
        corners = np.array([[sx * hx, sy * hy, -HOUSING_SETBACK_MM, 1.0] for sx in (-1, 1) for sy in (-1, 1)])
        z_P = (corners @ T_PS.T)[:, 2]
        margin = -self.plate.geometry.dot_height_mm - self.cfg.housing_clearance_mm
        if z_P.max() > margin:
            raise UnsafeContactError(
                f"commanded pose {np.round(u, 3).tolist()}: the sensor housing would come within "
                f"{-self.plate.geometry.dot_height_mm - z_P.max():.3f} mm of the dot tops "
                f"(world.housing_clearance_mm={self.cfg.housing_clearance_mm})")

    # -- the press cycle ------------------------------------------------------------------------
    def inspect(self, res: PressResult, plate: Plate, line: int, ideal_T_PS: np.ndarray) -> Inspection:
        """The inspector's verdict on a press's image for ``line`` and the location's ideal pose.

        The inspector is pure code, so a verdict is computed once per press, line and ideal pose and
        kept with the press (``res.inspections``): a press that several readers share (the closed
        loop's strategies, :class:`learn.closed_loop.loop.Presses`) is inspected once.
        """
        key = (id(self.inspector), plate.plate_id, int(line), np.asarray(ideal_T_PS, np.float64).tobytes())
        got = res.inspections.get(key)
        if got is None:
            got = res.inspections[key] = self.inspector.inspect(res.frame.image, plate, res.T_PS_true, line,
                                                                ideal_T_PS)
        return got

    def press(self, u: np.ndarray) -> PressResult:
        """One press cycle at commanded pose ``u`` (mm, deg); see the module docstring."""
        u = np.asarray(u, dtype=float)
        if u.shape != (6,) or not np.all(np.isfinite(u)):
            raise UnsafeContactError(f"commanded pose {u.tolist()}: need 6 finite values [x, y, z mm, roll, pitch, "
                                     "yaw deg]")
        self.check_safety(u)  # 1. before any motion
        c = self.client
        T_cmd = pose_to_matrix(u)
        T_target = T_cmd.copy()
        T_target[:3, 3] += sample_repeatability(self.perturbation, self.rng)  # 2. the robot is not perfect
        T_target[:3, 3] += T_target[:3, 2] * self.taught_depth_mm  # the taught tool: deeper by the arm's give
        q_approach, q_true, T_BS_true, residual, steps = self._reach(T_target)  # 3. transit, descent, settling
        touching = [] if self.plate_body is None else [
            cp for cp in pb.getContactPoints(self.robot, self.plate_body, physicsClientId=c) if cp[8] < 0.0
        ]  # contact manifolds also hold points within the collision margin; only penetration counts
        if touching:
            raise UnsafeContactError(
                f"pose {np.round(u, 3).tolist()}: link {touching[0][3]} of the robot touched the plate "
                f"({-1000 * touching[0][8]:.3f} mm deep)")
        # 4. comply, 5. capture
        q_read = q_true  # what the encoders see
        if self.perturbation.robot.joint_stiffness_nm_per_rad:
            q_defl, T_BS_true = self.comply(q_true, T_BS_true)
            if self.perturbation.robot.output_encoders:
                q_read = q_defl
        T_PS_true = invert(self.T_BP_actual) @ T_BS_true
        frame = self.sensor.render(self.heightmap, T_PS_true, self.rng)
        q_meas = q_read + self.rng.standard_normal(N_JOINTS) * self.perturbation.robot.encoder_noise_rad
        T_BS_meas = forward_kinematics(q_meas) @ T_FLANGE_S
        T_BS_meas[:3, 3] -= T_BS_meas[:3, 2] * self.taught_depth_mm  # reported with the taught tool length
        # 6. retract
        self._set_joints(q_approach)
        return PressResult(u_commanded=u, T_BS_true=T_BS_true, T_BS_measured=T_BS_meas, T_PS_true=T_PS_true,
                           q_measured=q_meas, frame=frame, ik_residual_mm=residual, steps=steps)

    def _reach(self, T_target: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, int]:
        """Steps 2–3 of a press: IK for the approach and ``T_target``, transit, simulated descent and settling.

        Returns ``(q_approach, q, T_BS, ik_residual_mm, steps)``: the joints and sensor pose the position
        controller settled at (a few µm short of the target: the servo's steady state under gravity).
        """
        c, cfg = self.client, self.cfg
        T_approach = T_target.copy()
        T_approach[:3, 3] -= T_target[:3, 2] * self.contact.approach_mm  # back along z_S
        q_approach, _ = self.solve_ik(T_approach)
        q_contact, residual = self.solve_ik(T_target)
        self._set_joints(q_approach)  # transit (teleport), then a simulated descent along a joint-space ramp
        n = max(2, math.ceil(self.contact.approach_mm / cfg.descent_speed_mm_s / cfg.time_step_s))
        forces = JOINT_EFFORT_NM.tolist()
        steps = 0
        for s in range(1, n + 1):
            q_t = q_approach + (q_contact - q_approach) * (s / n)
            pb.setJointMotorControlArray(self.robot, range(N_JOINTS), pb.POSITION_CONTROL, targetPositions=q_t.tolist(),
                                         forces=forces, positionGains=[cfg.position_gain] * N_JOINTS,
                                         physicsClientId=c)
            pb.stepSimulation(physicsClientId=c)
            steps += 1
        for _ in range(cfg.settle_steps_max):
            pb.stepSimulation(physicsClientId=c)
            steps += 1
            states = pb.getJointStates(self.robot, range(N_JOINTS), physicsClientId=c)
            if max(abs(st[1]) for st in states) * cfg.time_step_s < cfg.settle_tolerance_rad:
                break
        return q_approach, self.joint_positions(), self.tcp_pose(), residual, steps

    COMPLY_TOL = 0.03  # relative force mismatch at which the compliance equilibrium is accepted (3 %: ~3 µm)
    COMPLY_MAX_STEPS = 12

    def comply(self, q: np.ndarray, T_BS: np.ndarray, T_BP: np.ndarray | None = None) -> tuple[np.ndarray, np.ndarray]:
        """The arm's equilibrium under the gel's push: ``(deflected joints, deflected T_BS)``.

        ``q`` and ``T_BS`` are the rigid arm's (position control at its target). The wrench of a
        force F along −z_S through the centre of pressure c (S) is ``w = F·ŵ``; the gears twist by
        ``Δq = F·K⁻¹Jᵀŵ`` (J of our forward kinematics at q, metres and radians; K the joint
        stiffnesses), the sensor moves by ``FK(q + Δq)·FK(q)⁻¹``, and F must equal the gel's force at
        the moved pose: regula falsi (Illinois) on ``h(F) = F_gel(pose(F)) − F`` over the bracket
        [0, F_gel at the rigid pose], until |h| ≤ 3 % of F (the deflection then to ~3 µm). The direction
        ŵ is the rigid contact's.
        """
        T_BP_inv = invert(self.T_BP_actual if T_BP is None else T_BP)
        F0, cop = self.sensor.contact_force(self.heightmap, T_BP_inv @ T_BS)
        if F0 <= 0:
            return q, T_BS
        k = np.asarray(self.perturbation.robot.joint_stiffness_nm_per_rad, dtype=float)
        f = -T_BS[:3, 2]  # the plate pushes the sensor back along −z_S (unit, B)
        r = T_BS[:3, :3] @ np.array([cop[0], cop[1], 0.0]) / 1000.0  # lever arm (m) from the TCP
        w_hat = np.concatenate([f, np.cross(r, f)])  # per newton: force (N), moment (N·m)
        J = jacobian(q, T_FLANGE_S)
        J[:3] /= 1000.0  # mm/rad → m/rad
        dq_per_n = (J.T @ w_hat) / k  # rad per newton
        T_fk_inv = invert(forward_kinematics(q) @ T_FLANGE_S)

        def pose(F: float) -> tuple[np.ndarray, np.ndarray]:
            qd = q + F * dq_per_n
            return qd, T_BS @ (T_fk_inv @ forward_kinematics(qd) @ T_FLANGE_S)

        def h(F: float) -> float:
            return self.sensor.contact_force(self.heightmap, T_BP_inv @ pose(F)[1])[0] - F

        # h(0) = F0 > 0 and h(F0) ≤ 0 (the gel pushes less once the arm gives): a bracket, kept while
        # regula falsi (Illinois) narrows it
        lo, hlo = 0.0, F0
        hi, hhi = F0, h(F0)
        best = hi if abs(hhi) < hlo else lo
        if hhi < 0:
            side = 0
            for _ in range(self.COMPLY_MAX_STEPS):
                c = (lo * hhi - hi * hlo) / (hhi - hlo)
                hc = h(c)
                best = c
                if abs(hc) <= self.COMPLY_TOL * max(c, 1e-6):
                    break
                if hc > 0:
                    lo, hlo = c, hc
                    if side == 1:
                        hhi /= 2
                    side = 1
                else:
                    hi, hhi = c, hc
                    if side == -1:
                        hlo /= 2
                    side = -1
        return pose(best)

    def save_state(self) -> dict:
        """Snapshot of the simulator (PyBullet state), the RNG and the plate pose."""
        return {
            "pybullet": pb.saveState(physicsClientId=self.client),
            "rng": self.rng.bit_generator.state,
            "T_BP_actual": None if self.T_BP_actual is None else self.T_BP_actual.copy(),
        }

    def restore_state(self, state: dict) -> None:
        """Return to a :meth:`save_state` snapshot (same plate placed)."""
        pb.restoreState(stateId=state["pybullet"], physicsClientId=self.client)
        self.rng.bit_generator.state = state["rng"]
        if state["T_BP_actual"] is not None and self.plate_body is not None:
            self.T_BP_actual = state["T_BP_actual"].copy()
            p, q = _to_pb(self.T_BP_actual)
            pb.resetBasePositionAndOrientation(self.plate_body, p, q, physicsClientId=self.client)
