"""Twin benchmarks (JSON): sensor frames/s vs PyBullet's TinyRenderer depth camera, press cycles/s.

    .venv/bin/python -m benchmarks.twin [--frames 200] [--presses 60]

* ``sensor``: frames/s of :class:`twin.sensor.TactileSensor` at 700 × 400 on one core
  (``cv2.setNumThreads(1)``; the compiled kernels are single-threaded), for the paper's image path
  (``rgb=False``: penetration, spreading, shear, luminance optics, contrast mapping, force) at the ideal
  contact of corpus plate en01 and at a tilted (0.4°, −0.3°, 0.5°), offset, 0.05 mm deeper contact where
  the gel meets the base in one corner (the costly case), and there with the colour image too
  (``rgb=True``). ``first_frame_s``: the first frame of a process (kernels loaded from numba's cache, or
  compiled on a machine's very first run). ``contact_solve_*``: the gel's contact solve alone on each
  case's interference, as the sensor runs it (``auto``: few cells iterate on their influence matrix)
  and with FFT convolutions only (``fft_only``), side by side.
* ``camera``: PyBullet's TinyRenderer depth camera (``getCameraImage``, ``ER_TINY_RENDERER``) at the
  same resolution looking at the same plate (slab box + one sphere per dot) from the sensor pose,
  measured in the same run; ``ratio`` = sensor frames/s ÷ camera frames/s (target ≥ 40, ≥ 500 frames/s).
* ``press``: full press cycles per second (safety check, IK × 2, simulated descent, render, inspect).
* ``press_cycle_compliant_arm``: the same presses with the ``paper`` profile's compliant arm, side by
  side: the frame reusing the equilibrium's last contact solve (default) and solving it again.
"""

from __future__ import annotations

import argparse
import json
import platform
import sys
import time
from pathlib import Path

sys.path[:] = [p for p in sys.path if Path(p or ".").resolve() != Path(__file__).resolve().parent]

import cv2  # noqa: E402
import numpy as np  # noqa: E402
import pybullet as pb  # noqa: E402
from omegaconf import OmegaConf  # noqa: E402

from benchmarks.host import host  # noqa: E402
from plates.builder import corpus_plate  # noqa: E402
from plates.window import SensingWindow  # noqa: E402
from twin.contact import ContactConfig, ideal_contact_pose, ideal_T_PS, nominal_trajectory, perturbed_pose  # noqa: E402
from twin.perturbation import PerturbationConfig, RobotNoiseConfig  # noqa: E402
from twin.sensor import TactileSensor  # noqa: E402
from twin.world import TwinWorld, _to_pb  # noqa: E402


def bench_sensor(plate, hm, frames: int) -> dict:
    t0 = time.perf_counter()
    sensor = TactileSensor()
    ideal = ideal_T_PS(plate, 1, 3, ContactConfig(), SensingWindow())
    sensor.render(hm, ideal, np.random.default_rng(0))
    first = time.perf_counter() - t0  # construction + height-map block maxima + loading (or compiling) kernels
    from scipy.spatial.transform import Rotation

    tilted = ideal.copy()
    tilted[:3, :3] = Rotation.from_euler("xyz", [0.4, -0.3, 0.5], degrees=True).as_matrix()
    tilted[:3, 3] += [0.3, -0.2, 0.05]
    rng = np.random.default_rng(0)
    out = {}
    for name, T, rgb in (("ideal_contact", ideal, False), ("tilted_deep", tilted, False),
                         ("tilted_deep_with_rgb", tilted, True)):
        for _ in range(5):
            sensor.render(hm, T, rng, rgb=rgb)
        t0 = time.perf_counter()
        for _ in range(frames):
            sensor.forget_contact()  # the same pose each time: time its contact solve too, not the reused one
            sensor.render(hm, T, rng, rgb=rgb)
        dt = (time.perf_counter() - t0) / frames
        out[name] = {"ms_per_frame": round(dt * 1000, 3), "frames_per_s": round(1 / dt, 1)}
    out["first_frame_s"] = round(first, 3)
    # the contact solve alone, on each case's interference: few-cell (compiled) vs FFT iteration, side by side
    captured = []
    solve, pressure, default = sensor.gel.solve, sensor.gel.pressure, sensor.gel.dense_max
    sensor.gel.pressure = lambda g: captured.append(np.array(g, np.float64)) or pressure(g)  # a frame solves here
    for name, T in (("ideal_contact", ideal), ("tilted_deep", tilted)):
        captured.clear()
        sensor.render(hm, T, rng)
        g = captured[0]
        row = {"cells_in_reach": int((g > 0).sum()), "dense_max": default}
        for label, dense_max in (("auto", default), ("fft_only", 0)):
            sensor.gel.dense_max = dense_max
            t0 = time.perf_counter()
            for _ in range(frames):
                solve(g)
            row[f"{label}_ms"] = round((time.perf_counter() - t0) / frames * 1000, 3)
        out[f"contact_solve_{name}"] = row
    sensor.gel.pressure, sensor.gel.dense_max = pressure, default
    return out


def bench_camera(plate, frames: int) -> dict:
    c = pb.connect(pb.DIRECT)
    try:
        g = plate.geometry
        x0, y0, x1, y1 = plate.bounds_mm
        centres = plate.dot_centres()
        R, h, t = g.sphere_radius_mm, g.dot_height_mm, g.base_thickness_mm
        n = len(centres)
        pos = [[(x0 + x1) / 2000, (y0 + y1) / 2000, t / 2000]]
        pos += [[x / 1000, y / 1000, (R - h) / 1000] for x, y in centres]
        kinds = [pb.GEOM_BOX] + [pb.GEOM_SPHERE] * n
        half = [[(x1 - x0) / 2000, (y1 - y0) / 2000, t / 2000]] + [[0, 0, 0]] * n
        radii = [0.0] + [R / 1000] * n
        vis = pb.createVisualShapeArray(kinds, radii=radii, halfExtents=half, visualFramePositions=pos,
                                        physicsClientId=c)
        col = pb.createCollisionShapeArray(kinds, radii=radii, halfExtents=half, collisionFramePositions=pos,
                                           physicsClientId=c)
        T_BP = np.eye(4)
        T_BP[:3, :3] = np.diag([1.0, -1.0, -1.0])
        T_BP[:3, 3] = [300.0, 20.0, t]
        p, q = _to_pb(T_BP)
        pb.createMultiBody(0, col, vis, basePosition=p, baseOrientation=q, physicsClientId=c)
        T_PS = ideal_T_PS(plate, 1, 3, ContactConfig(), SensingWindow())
        eye = (T_BP @ T_PS)[:3, 3] / 1000 + np.array([0, 0, 0.02])  # camera 20 mm above the gel plane
        target = eye - np.array([0, 0, 0.05])
        view = pb.computeViewMatrix(eye.tolist(), target.tolist(), [0, 1, 0], physicsClientId=c)
        proj = pb.computeProjectionMatrixFOV(fov=41.1, aspect=700 / 400, nearVal=0.005, farVal=0.05, physicsClientId=c)
        for _ in range(2):
            pb.getCameraImage(700, 400, view, proj, renderer=pb.ER_TINY_RENDERER, physicsClientId=c)
        t0 = time.perf_counter()
        for _ in range(frames):
            _, _, _, depth, _ = pb.getCameraImage(700, 400, view, proj, renderer=pb.ER_TINY_RENDERER,
                                                  flags=pb.ER_NO_SEGMENTATION_MASK, physicsClientId=c)
        dt = (time.perf_counter() - t0) / frames
        assert np.asarray(depth).shape == (400, 700)
        return {"ms_per_frame": round(dt * 1000, 3), "frames_per_s": round(1 / dt, 2)}
    finally:
        pb.disconnect(physicsClientId=c)


def bench_press(plate, hm, presses: int, perturbation: PerturbationConfig | None = None,
                reuse_contact: bool = True) -> dict:
    cc, win = ContactConfig(), SensingWindow()
    rng = np.random.default_rng(0)
    with TwinWorld(perturbation=perturbation, rng=np.random.default_rng(1)) as w:
        w.sensor.reuse_contact = reuse_contact
        T_BP = w.place_plate(plate, hm)
        jobs = [(line, k) for line in range(4) for k in range(len(nominal_trajectory(plate, line, win)))]
        t0 = time.perf_counter()
        steps = 0
        for i in range(presses):
            line, k = jobs[i % len(jobs)]
            delta = rng.normal(0, [0.2, 0.2, 0.05, 0.2, 0.2])
            u = perturbed_pose(ideal_contact_pose(T_BP, plate, line, k, cc, win), T_BP, delta)
            res = w.press(u)
            w.inspector.inspect(res.frame.image, plate, res.T_PS_true, line, ideal_T_PS(plate, line, k, cc, win))
            steps += res.steps
        dt = (time.perf_counter() - t0) / presses
    return {"ms_per_press": round(dt * 1000, 2), "presses_per_s": round(1 / dt, 1),
            "sim_steps_per_press": steps / presses}


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--frames", type=int, default=200)
    parser.add_argument("--camera-frames", type=int, default=10)
    parser.add_argument("--presses", type=int, default=60)
    args = parser.parse_args()
    cv2.setNumThreads(1)
    plate, hm = corpus_plate("en01")
    sensor = bench_sensor(plate, hm, args.frames)
    camera = bench_camera(plate, args.camera_frames)
    press = bench_press(plate, hm, args.presses)
    # the paper profile's compliant arm (re-taught depth): its equilibrium solves the contact ≈ 3 times a
    # press; side by side, the last solve reused by the frame (the default) and solved again
    arm = OmegaConf.load(Path(__file__).resolve().parents[1] / "conf" / "perturbation" / "paper.yaml")["robot"]
    compliant = PerturbationConfig(robot=RobotNoiseConfig(**OmegaConf.to_container(arm)))
    press_compliant = {label: bench_press(plate, hm, args.presses, compliant, reuse)
                       for label, reuse in (("reused_last_solve", True), ("solved_again", False))}
    result = {
        "benchmark": "twin",
        "host": host(),
        "machine": {"python": platform.python_version(), "processor": platform.machine(), "cv2_threads": 1},
        "resolution": [700, 400],
        "sensor": sensor,
        "camera_tinyrenderer_depth": camera,
        "ratio_sensor_over_camera": {
            k: round(v["frames_per_s"] / camera["frames_per_s"], 1) for k, v in sensor.items()
            if isinstance(v, dict) and "frames_per_s" in v
        },
        "targets": {"sensor_frames_per_s": 500, "ratio": 40},
        "press_cycle": press,
        "press_cycle_compliant_arm": press_compliant,
    }
    print(json.dumps(result, indent=1))


if __name__ == "__main__":
    main()
