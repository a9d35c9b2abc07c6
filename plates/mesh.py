"""Watertight plate meshes with trimesh: base slab ∪ spherical-cap dots (a real boolean union).

Meshes are built in the *print frame* Q, which is P rotated 180° about its x axis:
``(x, y, z)_Q = (x, −y, −z)_P``. In Q the dots point up (+z, what slicers and PyBullet expect), the
base's top face lies at z = 0, the base fills −t ≤ z ≤ 0, and z equals the surface elevation of
:mod:`plates.heightmap`. Lengths in mm (STL has no unit; slicers read mm).

Each dot is a solid of revolution whose profile follows the sphere of radius R from the apex down
to the base plane, with a vertex exactly on the base circle (so the dot's base diameter is exact),
and continues 0.1 mm into the slab so that the union is a clean, robust overlap. The union is
computed by manifold3d through ``trimesh.boolean.union``.
"""

from __future__ import annotations

import numpy as np
import trimesh

from plates.geometry import BrailleGeometry
from plates.layout import Plate

Q_FROM_P = np.diag([1.0, -1.0, -1.0, 1.0])  # 4 × 4 homogeneous; its own inverse
EMBED_MM = 0.1  # how far each dot solid reaches into the slab


DEFAULT_TOLERANCE_MM = 0.004


def tessellation(g: BrailleGeometry, tolerance_mm: float = DEFAULT_TOLERANCE_MM) -> tuple[int, int]:
    """Facet counts ``(segments, rings)`` that keep a dot's *vertical* deviation below ``tolerance_mm``.

    The faceted cap lies inside the sphere; a chord of angle Δ sags ``ρ(1 − cos(Δ/2))`` and the
    vertical error is that sag divided by the cosine of the surface slope, worst at the rim where
    the slope is ``tan θ`` with ``sin θ = r / R``. Half the budget goes to each direction.
    """
    if not tolerance_mm > 0:
        raise ValueError(f"mesh.tolerance_mm={tolerance_mm}: must be > 0 (mm)")
    r, R = g.dot_radius_mm, g.sphere_radius_mm
    theta = np.arcsin(min(r / R, 1.0))
    half = tolerance_mm / 2
    slope = max(np.tan(theta), 1e-6)
    seg = np.pi / np.arccos(max(1.0 - half / (r * slope), -1.0))
    rings = theta / (2 * np.arccos(max(1.0 - half * np.cos(theta) / R, -1.0)))
    return max(int(np.ceil(seg)), 8), max(int(np.ceil(rings)), 2)


def dot_solid(g: BrailleGeometry, segments: int = 48, rings: int = 12, clearance_mm: float = 0.0) -> trimesh.Trimesh:
    """A single dot (spherical cap on a short cylinder stub) centred at the origin, base plane z = 0.

    Args:
        g: dot geometry.
        segments: facets around the axis (see :func:`tessellation`).
        rings: facets along the cap's arc.
        clearance_mm: grow the cap by this much in diameter and height (counter-plate recesses).
    """
    if segments < 8 or rings < 2:
        raise ValueError(f"mesh.segments={segments}, mesh.rings={rings}: need segments >= 8 and rings >= 2")
    d = g.dot_base_diameter_mm + clearance_mm
    h = g.dot_height_mm + clearance_mm / 2
    R = (d * d / 4 + h * h) / (2 * h)
    zc = h - R  # sphere centre (below the base plane for caps lower than a hemisphere)
    half_angle = np.arcsin(min(d / 2 / R, 1.0))
    angles = np.linspace(0.0, half_angle, rings + 1)  # from the apex down to the base circle
    arc = np.column_stack([R * np.sin(angles), zc + R * np.cos(angles)])
    arc[-1] = (d / 2, 0.0)  # exactly on the base circle
    z_bottom = -EMBED_MM
    profile = np.vstack([arc, [[d / 2, z_bottom], [0.0, z_bottom]]])[::-1]  # axis → rim → apex, r–z plane
    solid = trimesh.creation.revolve(profile, sections=segments)
    if solid.volume < 0:
        solid.invert()
    return solid


def _placed_dots(plate: Plate, facets: tuple[int, int], clearance_mm: float = 0.0,
                 mirror_x: float | None = None) -> list[trimesh.Trimesh]:
    template = dot_solid(plate.geometry, *facets, clearance_mm=clearance_mm)
    dots = []
    for x, y in plate.dot_centres():
        m = template.copy()
        xq = x if mirror_x is None else mirror_x - x
        m.apply_translation([xq, -y, 0.0])
        dots.append(m)
    return dots


def _slab(plate: Plate, z_top: float = 0.0) -> trimesh.Trimesh:
    x0, y0, x1, y1 = plate.bounds_mm
    t = plate.geometry.base_thickness_mm
    centre = [(x0 + x1) / 2, -(y0 + y1) / 2, z_top - t / 2]
    move = trimesh.transformations.translation_matrix(centre)
    return trimesh.creation.box(extents=[x1 - x0, y1 - y0, t], transform=move)


def _facets(plate: Plate, tolerance_mm: float, segments: int | None, rings: int | None) -> tuple[int, int]:
    auto_seg, auto_rings = tessellation(plate.geometry, tolerance_mm)
    return (segments or auto_seg, rings or auto_rings)


def plate_mesh(plate: Plate, tolerance_mm: float = DEFAULT_TOLERANCE_MM, segments: int | None = None,
               rings: int | None = None) -> trimesh.Trimesh:
    """The plate as one watertight body in frame Q (mm): slab ∪ all dots.

    Args:
        plate: the laid-out plate.
        tolerance_mm: largest vertical deviation of a faceted dot from the true cap.
        segments: facets around each dot (``None``: from ``tolerance_mm``).
        rings: facets along each dot's arc (``None``: from ``tolerance_mm``).

    Raises:
        RuntimeError: if the boolean engine returns a non-watertight or non-positive-volume body.
    """
    facets = _facets(plate, tolerance_mm, segments, rings)
    body = trimesh.boolean.union([_slab(plate), *_placed_dots(plate, facets)], engine="manifold")
    _check_body(body, "plate")
    return body


def counter_plate_mesh(plate: Plate, clearance_mm: float = 0.2, tolerance_mm: float = DEFAULT_TOLERANCE_MM,
                       segments: int | None = None, rings: int | None = None) -> trimesh.Trimesh:
    """The matching counter-plate (female die) in its own print frame: recesses face +z.

    The dots are mirrored about the plate's vertical centre line, so that the counter-plate,
    flipped face down onto the plate, meets every dot. Recesses are the caps grown by
    ``clearance_mm`` in diameter and height.
    """
    x0, _, x1, _ = plate.bounds_mm
    slab = _slab(plate, z_top=0.0)
    facets = _facets(plate, tolerance_mm, segments, rings)
    recesses = _placed_dots(plate, facets, clearance_mm=clearance_mm, mirror_x=x0 + x1)
    for r in recesses:  # a recess is the cap pushed down into the slab: flip it about z = 0
        r.apply_transform(np.diag([1.0, 1.0, -1.0, 1.0]))  # trimesh re-orients faces for det < 0
    body = trimesh.boolean.difference([slab, trimesh.boolean.union(recesses, engine="manifold")], engine="manifold")
    _check_body(body, "counter-plate")
    return body


def _check_body(body: trimesh.Trimesh, what: str) -> None:
    if not body.is_watertight or not body.is_volume or body.volume <= 0:
        raise RuntimeError(
            f"{what} mesh is not a closed manifold body (watertight={body.is_watertight}, "
            f"volume={body.volume:.3f} mm³); try other mesh.segments/mesh.rings"
        )
