"""Calibrating the gel against real presses: indenters → simulated force through the sensor → least squares.

A force–indentation file (the format of ``twin/assets/xense_gel_force.json``) lists indenters
pressed into a real gel: per indenter ``depth_mm`` (commanded travel after first contact),
``fz_mean_N`` and ``fz_std_N``, and a shape. Each indenter is simulated through the twin's own
sensor (:class:`twin.sensor.TactileSensor`: the same penetration, contact grid and gel solver as
every tactile frame), pressed into the gel at the window centre (straight, or at the rig's tilt); the force of the gel
model is linear in E and in E·ζ at a given indentation (displacement control: the contact area
does not depend on E), so two renders per depth give F(d) = E·(F₁(d) + ζ·F₂(d)) for any E, ζ.

The rig is part of a real press: the data's depth is commanded stage travel after the rig's own
first-contact event, so three properties of the rig are folded into it, each fitted with the gel,
reported, and never given to the sensor (:class:`Rig`):

* **series stiffness** k (N/mm) of the stage, the force sensor and the mounts: the gel's
  indentation d and the travel differ by F(d)/k;
* **misalignment** θ (degrees, about an in-plane axis at ``tilt_azimuth_deg``): a punch face is
  never exactly parallel to the gel, so a press starts on one edge and the whole face engages only
  after a travel of θ times the face's extent — longer for a larger punch, which steepens its
  early curve (its power-law exponent) more;
* **first contact** — the rig stops its approach when the force reaches ``first_contact_n`` (the
  shipped presses: 0.025 N) and starts counting travel ``contact_offset_mm`` later (the approach's
  overshoot before it stops: speed × the detection loop's latency).

So commanded travel c and the gel's indentation d are related by
c = d + F(d)/k − c₀ − offset, with c₀ the travel at which F = ``first_contact_n``. The misalignment
is simulated (the indenter is pressed tilted through the sensor); the fit runs over a grid of tilts
and interpolates between them, then re-renders at the fitted tilt for the report.

The fit is weighted least squares: each press's residual over its measured standard deviation
(``weights=std``, the χ² of the data), or over its force (``relative``); ``auto`` takes ``std``
when every press has one.

Shapes: ``circle`` (``radius_mm``), ``square`` (``side_mm``), ``rectangle`` (``width_mm``,
``height_mm``), ``sphere`` (``radius_mm``: a ball's cap) or ``heightmap`` (``file``: an ``.npz``
with ``elevation_mm`` (H, W) and ``resolution_mm``, centred on the window); flat indenters are
``height_mm`` tall (default 5). An indenter named ``circle_r<R>`` or ``square_d<S>`` (the shipped
file's names) needs no ``shape`` entry.
"""

from __future__ import annotations

import json
import math
import re
from dataclasses import dataclass, field, replace
from pathlib import Path

import numpy as np
from scipy.optimize import least_squares

from plates.heightmap import HeightMap
from plates.window import SensingWindow
from twin.sensor import SensorConfig, TactileSensor

FITTABLE = ("gel_modulus_mpa", "gel_stiffening", "rig_stiffness_n_per_mm", "rig_tilt_deg", "rig_contact_offset_mm",
            "gel_thickness_mm", "gel_poisson")
BOUNDS = {"gel_modulus_mpa": (0.01, 50.0), "gel_stiffening": (0.0, 500.0), "rig_stiffness_n_per_mm": (1.0, 1e5),
          "rig_tilt_deg": (0.0, 3.0), "rig_contact_offset_mm": (0.0, 0.2),
          "gel_thickness_mm": (0.5, 10.0), "gel_poisson": (0.0, 0.49)}
TILT_GRID_DEG = (0.0, 0.25, 0.5, 0.75, 1.0, 1.25, 1.5, 2.0, 2.5, 3.0)  # where the tilted presses are rendered
WEIGHTS = ("auto", "std", "relative")


class CalibrationError(ValueError):
    """A force file, an indenter or a fit request that cannot be used (the message names it)."""


@dataclass(frozen=True)
class Rig:
    """The press rig's part of a real force–indentation curve (see the module docstring).

    Attributes:
        stiffness_n_per_mm: series stiffness of stage, force sensor and mounts (None: rigid).
        tilt_deg: misalignment of the indenter's face against the gel (degrees).
        tilt_azimuth_deg: direction of the tilt's axis in the gel plane (degrees from the sensor's x).
        contact_offset_mm: travel between the first-contact event and the first counted step (mm).
        first_contact_n: the force at which the rig declares first contact (N; 0: the geometric contact).
    """

    stiffness_n_per_mm: float | None = None
    tilt_deg: float = 0.0
    tilt_azimuth_deg: float = 0.0
    contact_offset_mm: float = 0.0
    first_contact_n: float = 0.0

    def __post_init__(self) -> None:
        k = self.stiffness_n_per_mm
        if k is not None and not (math.isfinite(k) and k > 0):
            raise CalibrationError(f"rig_stiffness_n_per_mm={k}: must be > 0 (N/mm) or null (a rigid rig)")
        checks = {"rig_tilt_deg": (self.tilt_deg, BOUNDS["rig_tilt_deg"]),
                  "rig_contact_offset_mm": (self.contact_offset_mm, BOUNDS["rig_contact_offset_mm"]),
                  "first_contact_n": (self.first_contact_n, (0.0, 5.0)),
                  "rig_tilt_azimuth_deg": (self.tilt_azimuth_deg, (-360.0, 360.0))}
        for name, (v, (lo, hi)) in checks.items():
            if not (math.isfinite(v) and lo <= v <= hi):
                raise CalibrationError(f"{name}={v}: allowed {lo} to {hi}")

    def as_dict(self) -> dict:
        """The rig as the report's ``rig_*`` fields (rounded)."""
        k = self.stiffness_n_per_mm
        return {"rig_stiffness_n_per_mm": None if k is None else round(k, 4),
                "rig_tilt_deg": round(self.tilt_deg, 4), "rig_tilt_azimuth_deg": round(self.tilt_azimuth_deg, 4),
                "rig_contact_offset_mm": round(self.contact_offset_mm, 5), "first_contact_n": self.first_contact_n}

    @classmethod
    def from_dict(cls, fields: dict) -> Rig:
        """The rig of :meth:`as_dict`'s fields (a report's, or a ``gel_fit.json``'s ``rig`` map)."""
        k = fields["rig_stiffness_n_per_mm"]
        return cls(None if k is None else float(k), *(float(fields[name]) for name in (
            "rig_tilt_deg", "rig_tilt_azimuth_deg", "rig_contact_offset_mm", "first_contact_n")))


@dataclass(frozen=True)
class Indenter:
    """One measured indenter: its shape and its presses (mm, N)."""

    name: str
    shape: dict
    depth_mm: np.ndarray
    force_n: np.ndarray
    std_n: np.ndarray


def _shape_from_name(name: str) -> dict | None:
    m = re.fullmatch(r"circle_r(\d+(?:\.\d+)?)", name)
    if m:
        return {"kind": "circle", "radius_mm": float(m.group(1))}
    m = re.fullmatch(r"square_d(\d+(?:\.\d+)?)", name)
    if m:
        return {"kind": "square", "side_mm": float(m.group(1))}
    return None


def load_presses(path: str | Path, only: list[str] | None = None) -> list[Indenter]:
    """The indenters of a force–indentation file (see the module docstring).

    Raises:
        CalibrationError: a missing or malformed file, an unknown indenter, inconsistent arrays.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        entries = doc["indenters"]
    except (OSError, json.JSONDecodeError, KeyError, TypeError) as exc:
        raise CalibrationError(f"data={str(p)!r}: not a force–indentation file with an 'indenters' map "
                               f"({exc})") from None
    if only is not None:
        unknown = [n for n in only if n not in entries]
        if unknown:
            raise CalibrationError(f"indenters={list(only)}: {unknown} not in {p} (it has {sorted(entries)})")
        entries = {n: entries[n] for n in only}
    out = []
    for name, e in entries.items():
        shape = e.get("shape") or _shape_from_name(name)
        if shape is None:
            raise CalibrationError(f"indenter {name!r} in {p}: no 'shape' entry and its name is not circle_r<R> or "
                                   "square_d<S>; give shape: {kind: circle|square|rectangle|sphere|heightmap, ...}")
        try:
            d, f = np.asarray(e["depth_mm"], float), np.asarray(e["fz_mean_N"], float)
            s = np.asarray(e.get("fz_std_N", np.zeros_like(f)), float)
        except (KeyError, TypeError, ValueError) as exc:
            raise CalibrationError(f"indenter {name!r} in {p}: needs depth_mm and fz_mean_N lists ({exc})") from None
        if not (d.shape == f.shape == s.shape and d.ndim == 1 and len(d) >= 2):
            raise CalibrationError(f"indenter {name!r} in {p}: depth_mm, fz_mean_N, fz_std_N need the same length ≥ 2")
        if not (np.all(np.isfinite(d)) and np.all(np.isfinite(f)) and np.all(d > 0) and np.all(np.diff(d) > 0)):
            raise CalibrationError(f"indenter {name!r} in {p}: depths must be finite, > 0 and increasing")
        if d.max() > 2.0:
            raise CalibrationError(f"indenter {name!r} in {p}: depth {d.max()} mm > 2 mm, beyond the gel model")
        out.append(Indenter(name, dict(shape), d, f, s))
    if not out:
        raise CalibrationError(f"data={str(p)!r}: no indenters")
    return out


def indenter_heightmap(shape: dict, window: SensingWindow, resolution_mm: float = 0.035,
                       base: Path | None = None) -> tuple[HeightMap, float]:
    """The indenter as a height map centred on the window, and its top's elevation (mm)."""
    kind = shape.get("kind")
    if kind == "heightmap":
        f = Path(shape["file"])
        f = f if f.is_absolute() or base is None else base / f
        with np.load(f) as z:
            elev = np.asarray(z["elevation_mm"], np.float32)
            res = float(z["resolution_mm"])
        h, w = elev.shape
        return HeightMap(elev, res, (-(w - 1) / 2 * res, -(h - 1) / 2 * res)), float(elev.max())
    half_w, half_h = window.width_mm / 2 + 1.0, window.height_mm / 2 + 1.0
    xs = np.arange(-half_w, half_w + 1e-9, resolution_mm)
    ys = np.arange(-half_h, half_h + 1e-9, resolution_mm)
    X, Y = np.meshgrid(xs, ys)
    top = float(shape.get("height_mm", 5.0))
    if kind == "circle":
        inside = np.hypot(X, Y) <= float(shape["radius_mm"])
    elif kind == "square":
        inside = (np.abs(X) <= shape["side_mm"] / 2) & (np.abs(Y) <= shape["side_mm"] / 2)
    elif kind == "rectangle":
        inside = (np.abs(X) <= shape["width_mm"] / 2) & (np.abs(Y) <= shape["height_mm"] / 2)
    elif kind == "sphere":
        R = float(shape["radius_mm"])
        elev = np.sqrt(np.maximum(R * R - X * X - Y * Y, 0.0))
        return HeightMap(elev.astype(np.float32), resolution_mm, (float(xs[0]), float(ys[0]))), R
    else:
        raise CalibrationError(f"indenter shape kind={kind!r}: allowed circle, square, rectangle, sphere, heightmap")
    elev = np.where(inside, top, 0.0).astype(np.float32)
    return HeightMap(elev, resolution_mm, (float(xs[0]), float(ys[0]))), top


def press_pose(hm: HeightMap, depth_mm: float, tilt_deg: float = 0.0, azimuth_deg: float = 0.0) -> np.ndarray:
    """``T_PS`` of the gel pressed ``depth_mm`` past its first (geometric) contact with the indenter.

    The gel plane is tilted by ``tilt_deg`` about the in-plane axis at ``azimuth_deg``; the depth
    is measured along its normal from the indenter's point that touches first.
    """
    th, ph = math.radians(tilt_deg), math.radians(azimuth_deg)
    axis = np.array([math.cos(ph), math.sin(ph), 0.0])
    K = np.array([[0.0, -axis[2], axis[1]], [axis[2], 0.0, -axis[0]], [-axis[1], axis[0], 0.0]])
    R = np.eye(3) + math.sin(th) * K + (1.0 - math.cos(th)) * K @ K
    n = R[:, 2]
    ys, xs = np.nonzero(hm.elevation_mm > 0)
    x = hm.origin_mm[0] + xs * hm.resolution_mm
    y = hm.origin_mm[1] + ys * hm.resolution_mm
    p_n = x * n[0] + y * n[1] - hm.elevation_mm[ys, xs] * n[2]  # p·n of the indenter's points (z_P = −elevation)
    T = np.eye(4)
    T[:3, :3] = R
    T[2, 3] = (depth_mm + float(p_n.min())) / n[2]  # the interference (o − p)·n peaks at depth_mm
    return T


def simulated_force(sensor: TactileSensor, hm: HeightMap, depth_mm: float, tilt_deg: float = 0.0,
                    azimuth_deg: float = 0.0) -> float:
    """Force (N) of the sensor pressed ``depth_mm`` past first contact with the indenter (see :func:`press_pose`)."""
    return sensor.render(hm, press_pose(hm, depth_mm, tilt_deg, azimuth_deg), np.random.default_rng(0)).force_n


def depth_grid(d_max_mm: float) -> np.ndarray:
    """Gel indentations the curves are rendered at: 2.5 µm steps to 0.1 mm (a tilted face engages there), then 20 µm."""
    fine = np.arange(0.0, 0.1, 0.0025)
    return np.concatenate([fine, np.arange(0.1, d_max_mm + 0.02 + 1e-9, 0.02)])


@dataclass
class ForceCurves:
    """F₁(d) and F₂(d) of each indenter on a grid of gel indentations, at E = 1 MPa (N), at one tilt."""

    depths: np.ndarray
    tilt_deg: float = 0.0
    f1: dict[str, np.ndarray] = field(default_factory=dict)
    f2: dict[str, np.ndarray] = field(default_factory=dict)


def force_curves(indenters: list[Indenter], sensor_cfg: SensorConfig, window: SensingWindow,
                 base: Path | None = None, tilt_deg: float = 0.0, azimuth_deg: float = 0.0,
                 d_max_mm: float | None = None) -> ForceCurves:
    """The two force terms per indenter (linear part and finite-strain part at unit E and ζ).

    ``d_max_mm``: how deep the curves reach (default: the deepest press plus the travel a rig's
    offset may add).
    """
    if d_max_mm is None:
        d_max_mm = max(float(i.depth_mm.max()) for i in indenters) + BOUNDS["rig_contact_offset_mm"][1]
    depths = depth_grid(d_max_mm)
    lin = TactileSensor(replace(sensor_cfg, gel_modulus_mpa=1.0, gel_stiffening=0.0), window)
    both = TactileSensor(replace(sensor_cfg, gel_modulus_mpa=1.0, gel_stiffening=1.0), window)
    out = ForceCurves(depths, tilt_deg)
    for ind in indenters:
        hm, _top = indenter_heightmap(ind.shape, window, base=base)
        f1 = np.array([simulated_force(lin, hm, d, tilt_deg, azimuth_deg) if d > 0 else 0.0 for d in depths])
        f12 = np.array([simulated_force(both, hm, d, tilt_deg, azimuth_deg) if d > 0 else 0.0 for d in depths])
        out.f1[ind.name], out.f2[ind.name] = f1, f12 - f1
    return out


def interpolate_curves(grid: list[ForceCurves], tilt_deg: float) -> ForceCurves:
    """Curves at ``tilt_deg``, linear between the two rendered tilts around it (same depths)."""
    tilts = np.array([c.tilt_deg for c in grid])
    j = int(np.clip(np.searchsorted(tilts, tilt_deg), 1, len(grid) - 1))
    a = float(np.clip((tilt_deg - tilts[j - 1]) / (tilts[j] - tilts[j - 1]), 0.0, 1.0))
    lo, hi = grid[j - 1], grid[j]
    out = ForceCurves(lo.depths, tilt_deg)
    for name in lo.f1:
        out.f1[name] = (1 - a) * lo.f1[name] + a * hi.f1[name]
        out.f2[name] = (1 - a) * lo.f2[name] + a * hi.f2[name]
    return out


def predict(curves: ForceCurves, name: str, commanded_mm: np.ndarray, E: float, zeta: float,
            rig: Rig | None = None) -> np.ndarray:
    """Force (N) at commanded travel after the rig's first contact (see the module docstring)."""
    rig = rig or Rig()
    F = E * (curves.f1[name] + zeta * curves.f2[name])
    k = rig.stiffness_n_per_mm
    cmd = curves.depths + (F / k if k else 0.0)  # travel from the geometric contact
    c0 = 0.0
    if rig.first_contact_n > 0:
        j = int(np.searchsorted(F, rig.first_contact_n))  # F is non-decreasing in the travel
        if j >= len(F):
            raise CalibrationError(f"indenter {name!r}: the simulated force never reaches first_contact_n="
                                   f"{rig.first_contact_n} N within {curves.depths[-1]:.2f} mm")
        if j > 0:
            a = (rig.first_contact_n - F[j - 1]) / (F[j] - F[j - 1])
            c0 = float(cmd[j - 1] + a * (cmd[j] - cmd[j - 1]))
    q = np.asarray(commanded_mm, float) + c0 + rig.contact_offset_mm
    if q.max() > cmd[-1]:
        raise CalibrationError(f"indenter {name!r}: commanded {q.max():.3f} mm is beyond the simulated curves "
                               f"({cmd[-1]:.3f} mm)")
    return np.interp(q, cmd, F)


def power_law_exponent(depth: np.ndarray, force: np.ndarray) -> float:
    """N of the least-squares fit F = c·dⁿ (log–log)."""
    return float(np.polyfit(np.log(depth), np.log(np.maximum(force, 1e-9)), 1)[0])


def pooled_fit(indenters: list[Indenter], forces: dict[str, np.ndarray], window: SensingWindow) -> dict | None:
    """F = c·A^a·d^b over every press of the flat indenters (A: the punch's area, mm²); None without two sizes."""
    rows = []
    flat = [i for i in indenters if i.shape.get("kind") in ("circle", "square", "rectangle")]
    if len({i.name for i in flat}) < 2:
        return None
    for ind in flat:
        hm, top = indenter_heightmap(ind.shape, window)
        area = float((hm.elevation_mm >= top - 1e-6).sum() * hm.resolution_mm ** 2)
        for d, f in zip(ind.depth_mm, forces[ind.name], strict=True):
            rows.append((math.log(area), math.log(d), math.log(max(f, 1e-9))))
    a = np.array(rows)
    coef = np.linalg.lstsq(np.column_stack([np.ones(len(a)), a[:, 0], a[:, 1]]), a[:, 2], rcond=None)[0]
    return {"c": round(float(math.exp(coef[0])), 4), "area_exponent": round(float(coef[1]), 4),
            "depth_exponent": round(float(coef[2]), 4)}


def _weights(indenters: list[Indenter], weights: str) -> tuple[str, dict[str, np.ndarray]]:
    """The residuals' scale per press: its measured std (``std``) or its force (``relative``)."""
    if weights not in WEIGHTS:
        raise CalibrationError(f"weights={weights!r}: allowed {list(WEIGHTS)}")
    has_std = all(np.all(i.std_n > 0) for i in indenters)
    if weights == "std" and not has_std:
        bad = next(i.name for i in indenters if not np.all(i.std_n > 0))
        raise CalibrationError(f"weights='std': indenter {bad!r} has presses without fz_std_N > 0; "
                               "use weights=relative (or auto)")
    use_std = weights == "std" or (weights == "auto" and has_std)
    return ("std" if use_std else "relative"), {i.name: (i.std_n if use_std else i.force_n) for i in indenters}


def fit(indenters: list[Indenter], sensor_cfg: SensorConfig, window: SensingWindow, params: list[str],
        rig: Rig | None = None, base: Path | None = None, weights: str = "auto",
        tilt_grid_deg: tuple[float, ...] = TILT_GRID_DEG) -> dict:
    """Weighted least squares over every press; returns the fitted values and the report.

    With no ``params`` nothing is fitted: the report is that of ``sensor_cfg``'s gel through ``rig``
    (how a calibrated model is checked on presses it was not fitted to). The parameters not in
    ``params`` stay at ``sensor_cfg``'s and ``rig``'s values. A fitted tilt
    is searched over the curves rendered at ``tilt_grid_deg`` (interpolated between them, started
    from three tilts), then the curves are rendered at the tilt found and the other parameters
    refined on them, so the report is the model's own.

    Raises:
        CalibrationError: an unknown parameter name or weighting.
    """
    bad = [p for p in params if p not in FITTABLE]
    if bad:
        raise CalibrationError(f"fit={list(params)}: allowed a subset of {list(FITTABLE)} ([]: evaluate the given "
                               "gel and rig on the presses)")
    rig = rig or Rig()
    weighting, sigma = _weights(indenters, weights)
    fit_k = "rig_stiffness_n_per_mm" in params
    start = {"gel_modulus_mpa": sensor_cfg.gel_modulus_mpa, "gel_stiffening": sensor_cfg.gel_stiffening,
             "rig_stiffness_n_per_mm": rig.stiffness_n_per_mm or 50.0, "rig_tilt_deg": rig.tilt_deg,
             "rig_contact_offset_mm": rig.contact_offset_mm, "gel_thickness_mm": sensor_cfg.gel_thickness_mm,
             "gel_poisson": sensor_cfg.gel_poisson}
    structural = [p for p in params if p in ("gel_thickness_mm", "gel_poisson")]
    cache: dict[tuple, ForceCurves] = {}

    def rendered(t: float, nu: float, tilt: float) -> ForceCurves:
        key = (round(t, 6), round(nu, 6), round(tilt, 6))
        if key not in cache:
            cfg = replace(sensor_cfg, gel_thickness_mm=key[0], gel_poisson=key[1])
            cache[key] = force_curves(indenters, cfg, window, base, key[2], rig.tilt_azimuth_deg)
        return cache[key]

    def curves_for(v: dict, exact: bool) -> ForceCurves:
        if "rig_tilt_deg" in params and not exact:
            return interpolate_curves([rendered(v["gel_thickness_mm"], v["gel_poisson"], t) for t in tilt_grid_deg],
                                      v["rig_tilt_deg"])
        return rendered(v["gel_thickness_mm"], v["gel_poisson"], v["rig_tilt_deg"])

    def rig_of(v: dict) -> Rig:
        return replace(rig, stiffness_n_per_mm=v["rig_stiffness_n_per_mm"] if fit_k else rig.stiffness_n_per_mm,
                       tilt_deg=v["rig_tilt_deg"], contact_offset_mm=v["rig_contact_offset_mm"])

    def solve(names: list[str], v0: dict, exact: bool):
        def unpack(x) -> dict:
            v = dict(v0)
            v.update(zip(names, (float(t) for t in x), strict=True))
            return v

        def residuals(x) -> np.ndarray:
            v = unpack(x)
            c, r = curves_for(v, exact), rig_of(v)
            return np.concatenate([(predict(c, i.name, i.depth_mm, v["gel_modulus_mpa"], v["gel_stiffening"], r)
                                    - i.force_n) / sigma[i.name] for i in indenters])

        lo = [BOUNDS[p][0] for p in names]
        hi = [BOUNDS[p][1] for p in names]
        step = {"diff_step": 0.02} if structural else {}
        starts = [v0]
        if "rig_tilt_deg" in names:  # the cost has more than one valley along the tilt
            starts = [{**v0, "rig_tilt_deg": t} for t in (0.25, 0.75, 1.5)]
        best = None
        for s0 in starts:
            x0 = np.clip([s0[p] for p in names], lo, hi)
            res = least_squares(residuals, x0, bounds=(lo, hi), x_scale="jac", **step)
            if best is None or res.cost < best.cost:
                best = res
        return unpack(best.x)

    values = solve(list(params), start, exact=False) if params else dict(start)
    if "rig_tilt_deg" in params:  # refine the rest on curves rendered at the tilt found
        rest = [p for p in params if p not in ("rig_tilt_deg", *structural)]
        if rest:
            values = solve(rest, values, exact=True)
    c, r = curves_for(values, exact=True), rig_of(values)
    sim = {i.name: predict(c, i.name, i.depth_mm, values["gel_modulus_mpa"], values["gel_stiffening"], r)
           for i in indenters}
    rep = report(indenters, sim, values, r, params, window)
    rep["weights"] = weighting
    return rep


def report(indenters: list[Indenter], sim: dict[str, np.ndarray], values: dict, rig: Rig,
           params: list[str], window: SensingWindow) -> dict:
    """The calibration's numbers: parameters, per-press table, per-indenter exponents, pooled fits, errors."""
    table, errs, inside = [], [], 0
    per = {}
    for ind in indenters:
        s = sim[ind.name]
        for d, real, std, f in zip(ind.depth_mm, ind.force_n, ind.std_n, s, strict=True):
            err = (f - real) / real
            errs.append(err)
            inside += abs(f - real) <= std
            table.append({"indenter": ind.name, "depth_mm": round(float(d), 4), "real_n": round(float(real), 4),
                          "std_n": round(float(std), 4), "sim_n": round(float(f), 4), "error_pct": round(100 * err, 2)})
        per[ind.name] = {"exponent_real": round(power_law_exponent(ind.depth_mm, ind.force_n), 4),
                         "exponent_sim": round(power_law_exponent(ind.depth_mm, s), 4),
                         "mae_pct": round(100 * float(np.mean(np.abs((s - ind.force_n) / ind.force_n))), 2)}
        per[ind.name]["exponent_error"] = round(per[ind.name]["exponent_sim"] - per[ind.name]["exponent_real"], 4)
    errs = np.array(errs)
    sensor = {k: round(float(values[k]), 6) for k in ("gel_modulus_mpa", "gel_stiffening", "gel_thickness_mm",
                                                      "gel_poisson")}
    return {
        "fitted": list(params), "sensor": sensor,
        **rig.as_dict(),
        "mae_pct": round(100 * float(np.mean(np.abs(errs))), 3),
        "max_abs_error_pct": round(100 * float(np.max(np.abs(errs))), 3),
        "rmse_n": round(float(np.sqrt(np.mean([(r["sim_n"] - r["real_n"]) ** 2 for r in table]))), 4),
        "within_one_std": f"{inside}/{len(table)}",
        "max_abs_exponent_error": round(max(abs(v["exponent_error"]) for v in per.values()), 4),
        "indenters": per,
        "pooled_real": pooled_fit(indenters, {i.name: i.force_n for i in indenters}, window),
        "pooled_sim": pooled_fit(indenters, sim, window),
        "presses": table,
    }


def load_rig(path: str | Path) -> Rig:
    """The rig of a calibration's ``gel_fit.json`` (its ``rig`` map) or ``calibration.json`` (``rig_*`` fields).

    Raises:
        CalibrationError: a missing or unreadable file, or one without the rig's fields.
    """
    p = Path(path)
    try:
        doc = json.loads(p.read_text(encoding="utf-8"))
        return Rig.from_dict(doc.get("rig", doc))
    except (OSError, json.JSONDecodeError, KeyError, TypeError, ValueError, AttributeError) as exc:
        raise CalibrationError(f"rig_file={str(p)!r}: not a gel_fit.json or calibration.json with the rig's "
                               f"rig_* fields ({exc})") from None


def shipped_summary(rep: dict, made_by: str) -> dict:
    """The report in the format of ``twin/assets/gel_fit.json`` (the sensor's defaults read ``parameters``)."""
    fitted_gel = [p for p in rep["fitted"] if p.startswith("gel_")]
    return {
        "parameters": {k: rep["sensor"][k] for k in ("gel_modulus_mpa", "gel_stiffening")},
        "fixed": {k: rep["sensor"][k] for k in ("gel_thickness_mm", "gel_poisson") if k not in fitted_gel},
        "rig": {k: rep[k] for k in Rig().as_dict()},
        "fitted": rep["fitted"], "weights": rep.get("weights"), "made_by": made_by,
        **{k: rep[k] for k in ("mae_pct", "max_abs_error_pct", "rmse_n", "within_one_std", "max_abs_exponent_error",
                               "indenters", "pooled_real", "pooled_sim")},
    }


def table_markdown(rep: dict) -> str:
    """``calibration.md``: parameters, errors, per-indenter exponents and the per-press table."""
    s = rep["sensor"]
    lines = ["# Gel calibration", "",
             f"Fitted: {', '.join(rep['fitted'])}. Gel: E = {s['gel_modulus_mpa']} MPa, ν = {s['gel_poisson']}, "
             f"t = {s['gel_thickness_mm']} mm, ζ = {s['gel_stiffening']}; rig: stiffness "
             f"{rep['rig_stiffness_n_per_mm'] or '∞'} N/mm, tilt {rep['rig_tilt_deg']}° (axis at "
             f"{rep['rig_tilt_azimuth_deg']}°), first contact at {rep['first_contact_n']} N + "
             f"{rep['rig_contact_offset_mm']} mm. Residuals weighted by {rep.get('weights', 'relative')}.", "",
             f"Mean absolute error {rep['mae_pct']} % (max {rep['max_abs_error_pct']} %), RMSE {rep['rmse_n']} N, "
             f"{rep['within_one_std']} presses within the real ±1 std.", "",
             f"Pooled F = c·A^a·d^b (flat punches) — real: {rep['pooled_real']}; simulated: {rep['pooled_sim']}.", "",
             "| indenter | exponent real | exponent sim | error | MAE % |", "|---|---|---|---|---|"]
    for name, v in rep["indenters"].items():
        lines.append(f"| {name} | {v['exponent_real']} | {v['exponent_sim']} | {v['exponent_error']:+.3f} | "
                     f"{v['mae_pct']} |")
    lines += ["", "| indenter | depth mm | real N | std N | simulated N | error % |", "|---|---|---|---|---|---|"]
    lines += [f"| {r['indenter']} | {r['depth_mm']} | {r['real_n']} | {r['std_n']} | {r['sim_n']} | "
              f"{r['error_pct']:+.1f} |" for r in rep["presses"]]
    return "\n".join(lines) + "\n"


def curves_figure(rep: dict, indenters: list[Indenter], path: Path) -> None:
    """Real (mean ± std) against simulated force–indentation curves."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots(figsize=(7, 4.5))
    by = {}
    for r in rep["presses"]:
        by.setdefault(r["indenter"], []).append(r)
    for k, ind in enumerate(indenters):
        colour = f"C{k}"
        ax.errorbar(ind.depth_mm, ind.force_n, yerr=ind.std_n, fmt="o", ms=3, color=colour, label=f"{ind.name} real")
        ax.plot(ind.depth_mm, [r["sim_n"] for r in by[ind.name]], "-", color=colour, label=f"{ind.name} sim")
    ax.set_xlabel("commanded depth after first contact (mm)")
    ax.set_ylabel("normal force (N)")
    ax.set_title(f"gel model vs real presses: MAE {rep['mae_pct']} %")
    ax.legend(fontsize=7, ncol=2)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
