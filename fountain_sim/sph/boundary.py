"""Solid walls: boundary particles after Akinci et al. (2012), "Versatile rigid-fluid coupling for
incompressible SPH", and the last-resort domain clamp.

Wall surfaces from the scene geometry (box container, cylindrical basin with floor, nozzle column)
are sampled with one layer of particles at the fluid spacing. Each boundary particle b carries
psi_b = rho0 * V_b with V_b = 1 / sum_k W_bk over its boundary neighbours (Akinci eq. 4), which
makes an irregular or dense sampling contribute the same density as a regular one. Fluid particles
add sum_b psi_b W_ib to their density and feel the pressure force -psi_b p_i / rho_i^2 grad W_ib
(Akinci eq. 10). Walls are static, so they are sorted into their own grid once.
"""
from __future__ import annotations

import math

import numpy as np
from numba import njit, prange

from .grid import UniformGrid, row_span
from .kernels import kernel_values, kernel_w


def _axis(a: float, b: float, spacing: float) -> np.ndarray:
    """Evenly spaced samples from a to b inclusive, about ``spacing`` apart."""
    count = max(1, int(round((b - a) / spacing))) + 1
    return np.linspace(a, b, count)


def sample_box(lo, hi, spacing: float, open_top: bool = True) -> np.ndarray:
    """Inner faces of an axis-aligned container [lo, hi] (floor, four walls, lid unless open_top)."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    xs, ys, zs = (_axis(lo[k], hi[k], spacing) for k in range(3))
    faces = []
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    faces.append(np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, lo[2])], 1))
    if not open_top:
        faces.append(np.stack([gx.ravel(), gy.ravel(), np.full(gx.size, hi[2])], 1))
    gx, gz = np.meshgrid(xs, zs, indexing="ij")
    for y in (lo[1], hi[1]):
        faces.append(np.stack([gx.ravel(), np.full(gx.size, y), gz.ravel()], 1))
    gy, gz = np.meshgrid(ys, zs, indexing="ij")
    for x in (lo[0], hi[0]):
        faces.append(np.stack([np.full(gy.size, x), gy.ravel(), gz.ravel()], 1))
    return _dedupe(np.concatenate(faces), spacing)


def sample_disk(center, radius: float, spacing: float) -> np.ndarray:
    """Filled disk in the plane z = center[2]: concentric rings ``spacing`` apart."""
    cx, cy, cz = center
    points = [(cx, cy, cz)]
    for r in _axis(0.0, radius, spacing)[1:]:
        count = max(6, int(round(2 * math.pi * r / spacing)))
        a = np.arange(count) * (2 * math.pi / count)
        points.extend(zip(cx + r * np.cos(a), cy + r * np.sin(a), np.full(count, cz)))
    return np.asarray(points, float)


def sample_cylinder_side(center, radius: float, height: float, spacing: float) -> np.ndarray:
    """Lateral surface of a vertical cylinder from z = center[2] to center[2] + height."""
    cx, cy, cz = center
    count = max(6, int(round(2 * math.pi * radius / spacing)))
    a = np.arange(count) * (2 * math.pi / count)
    rows = []
    for z in _axis(cz, cz + height, spacing):
        rows.append(np.stack([cx + radius * np.cos(a), cy + radius * np.sin(a), np.full(count, z)], 1))
    return np.concatenate(rows)


def sample_basin(center, radius: float, height: float, spacing: float) -> np.ndarray:
    """Cylindrical basin: floor disk at center (its floor centre) and wall up to ``height``."""
    return _dedupe(np.concatenate([sample_disk(center, radius, spacing),
                                   sample_cylinder_side(center, radius, height, spacing)]), spacing)


def sample_nozzle(position, radius: float, height: float, spacing: float) -> np.ndarray:
    """Solid nozzle column: side wall from position.z - height up to its top cap at ``position``."""
    px, py, pz = position
    side = sample_cylinder_side((px, py, pz - height), radius, height, spacing)
    return _dedupe(np.concatenate([side, sample_disk((px, py, pz), radius, spacing)]), spacing)


def _dedupe(points: np.ndarray, spacing: float) -> np.ndarray:
    """Drop points closer than spacing/4 to an earlier one (shared edges of faces)."""
    keys = np.round(points / (0.25 * spacing)).astype(np.int64)
    _, first = np.unique(keys, axis=0, return_index=True)
    return points[np.sort(first)]


def sample_geometry(items: list[dict], spacing: float) -> np.ndarray:
    """Boundary particles for the scene's ``boundaries:`` list.

    Samples sit half a spacing *behind* each wall surface (outside a container, inside a column),
    while fluid lattices start half a spacing in front of it: fluid and wall particles are then one
    spacing apart, where a single Akinci layer gives a resting fluid particle its rest density to
    about 6 % (at half a spacing it would be 57 % too dense and the fluid would start with a jolt).
    """
    half = 0.5 * spacing
    parts = [np.zeros((0, 3))]
    for item in items:
        t = item["type"]
        if t == "box":
            lo = np.asarray(item["min"], float) - half
            hi = np.asarray(item["max"], float) + half
            parts.append(sample_box(lo, hi, spacing, item["open_top"]))
        elif t == "basin":
            c = np.asarray(item["center"], float) - [0.0, 0.0, half]
            parts.append(sample_basin(c, item["radius"] + half, item["height"] + half, spacing))
        elif t == "nozzle":
            top = np.asarray(item["position"], float) - [0.0, 0.0, half]
            parts.append(sample_nozzle(top, max(item["radius"] - half, 0.25 * spacing), item["height"] - half,
                                       spacing))
        else:  # pragma: no cover - the scene schema rejects other types
            raise ValueError(t)
    return _dedupe(np.concatenate(parts), spacing)


@njit(cache=True, parallel=True)
def _boundary_volumes(pos, n, cell, cell_start, dims, h, kind, out):
    """V_b = 1 / sum_k W(x_b - x_k) over boundary particles k, self included (Akinci eq. 4)."""
    for i in prange(n):
        c = cell[i]
        cx = c % dims[0]
        cy = (c // dims[0]) % dims[1]
        cz = c // (dims[0] * dims[1])
        s = 0.0
        for dz in range(-1, 2):
            z = cz + dz
            if z < 0 or z >= dims[2]:
                continue
            for dy in range(-1, 2):
                y = cy + dy
                if y < 0 or y >= dims[1]:
                    continue
                a, e = row_span(cell_start, dims, cx, y, z)
                for j in range(a, e):
                    d0 = pos[i, 0] - pos[j, 0]
                    d1 = pos[i, 1] - pos[j, 1]
                    d2 = pos[i, 2] - pos[j, 2]
                    s += kernel_w(math.sqrt(d0 * d0 + d1 * d1 + d2 * d2), h, kind)
        out[i] = 1.0 / s


def sheet_correction(spacing: float, h: float, kind: int) -> float:
    """Factor on Akinci's V_b so that a fluid particle resting one spacing above a flat, regularly
    sampled wall has exactly the rest density.

    One layer of boundary particles stands in for the missing half-space of fluid only roughly
    (about 6 % too dense at one spacing with the cubic kernel); the error would start every resting
    fluid with a pressure jolt far above rho g d. Computed from lattice sums, so it holds for any
    kernel and support factor.
    """
    n = int(math.ceil(h / spacing)) + 1
    ax = np.arange(-n, n + 1) * spacing
    x, y, z = np.meshgrid(ax, ax, ax, indexing="ij")
    w = kernel_values(np.sqrt(x * x + y * y + z * z).ravel(), h, kind).reshape(x.shape)
    fluid = w[:, :, n:].sum() / w.sum()               # rho / rho0 from the fluid half-space (z >= 0)
    sheet = w[:, :, n - 1].sum() / w[:, :, n].sum()   # rho / rho0 from a sheet one spacing below
    return float((1.0 - fluid) / sheet)


class BoundaryParticles:
    """Static wall samples sorted on a grid identical to the fluid grid; ``psi`` [kg] per particle."""

    def __init__(self, positions: np.ndarray, lo, hi, support: float, kernel: int, rest_density: float,
                 spacing: float):
        n = positions.shape[0]
        self.grid = UniformGrid(lo, hi, support, max(n, 1))
        pos = np.ascontiguousarray(positions, dtype=np.float64).reshape(-1, 3)
        if n:
            order = self.grid.sort(pos, n)
            pos = pos[order]
        self.position = pos
        self.n = n
        self.volume = np.zeros(n)
        if n:
            _boundary_volumes(pos, n, self.grid.cell, self.grid.cell_start, self.grid.dims, support, kernel,
                              self.volume)
            self.volume *= sheet_correction(spacing, support, kernel)
        self.psi = np.zeros(n)
        self.set_rest_density(rest_density)

    def set_rest_density(self, rest_density: float) -> None:
        np.multiply(self.volume, rest_density, out=self.psi)


@njit(cache=True, parallel=True)
def clamp_to_domain(pos, vel, n, lo, hi):
    """Last resort: put particles that left the domain back on its face and stop their outward
    velocity. Returns how many coordinates were clamped; walls should keep this at 0."""
    count = 0
    for i in prange(n):
        for a in range(3):
            if pos[i, a] < lo[a]:
                pos[i, a] = lo[a]
                if vel[i, a] < 0.0:
                    vel[i, a] = 0.0
                count += 1
            elif pos[i, a] > hi[a]:
                pos[i, a] = hi[a]
                if vel[i, a] > 0.0:
                    vel[i, a] = 0.0
                count += 1
    return count


# ------------------------------------------------------------------------------ analytic collision
#: plane rows: axis, offset, shape (0: rectangle, 1: disk), then rect (u0, u1, v0, v1) on the other two
#: axes in order, or disk (cx, cy, r, unused) for z planes
#: cylinder rows (vertical): cx, cy, radius, zmin, zmax
def wall_surfaces(items: list[dict]) -> tuple[np.ndarray, np.ndarray]:
    """The geometric wall surfaces of the scene, as (planes, cylinders) arrays for ``collide``."""
    planes, cylinders = [], []
    for item in items:
        t = item["type"]
        if t == "box":
            lo, hi = item["min"], item["max"]
            for axis in range(3):
                u, v = [a for a in range(3) if a != axis]
                for offset in (lo[axis], hi[axis]):
                    if axis == 2 and offset == hi[2] and item["open_top"]:
                        continue
                    planes.append([axis, offset, 0, lo[u], hi[u], lo[v], hi[v]])
        elif t == "basin":
            cx, cy, z0 = item["center"]
            planes.append([2, z0, 1, cx, cy, item["radius"], 0.0])
            cylinders.append([cx, cy, item["radius"], z0, z0 + item["height"]])
        elif t == "nozzle":
            cx, cy, top = item["position"]
            planes.append([2, top, 1, cx, cy, item["radius"], 0.0])
            cylinders.append([cx, cy, item["radius"], top - item["height"], top])
    return (np.asarray(planes, dtype=np.float64).reshape(-1, 7),
            np.asarray(cylinders, dtype=np.float64).reshape(-1, 5))


@njit(cache=True, parallel=True)
def collide(pos, vel, n, dt, planes, cylinders):
    """Stop particles that crossed a wall surface during the last step (old position x - dt v).

    Boundary particles repel only compressed fluid (pressure is clamped at 0), so a lone spray
    particle, whose density stays below rho0 even at a wall, would pass straight through. Here such
    a particle is put back on the side it came from, a hair off the surface, with its normal
    velocity removed (inelastic, free slip). Returns the number of such corrections.
    """
    count = 0
    eps = 1e-6
    for i in prange(n):
        for k in range(planes.shape[0]):
            axis = int(planes[k, 0])
            off = planes[k, 1]
            new = pos[i, axis] - off
            old = new - dt * vel[i, axis]
            if (old >= 0.0) == (new >= 0.0):
                continue
            # where it crossed
            f = old / (old - new)
            inside = False
            if planes[k, 2] == 0.0:
                u = 1 if axis == 0 else 0
                v = 1 if axis == 2 else 2
                pu = pos[i, u] - dt * vel[i, u] * (1.0 - f)
                pv = pos[i, v] - dt * vel[i, v] * (1.0 - f)
                inside = planes[k, 3] <= pu <= planes[k, 4] and planes[k, 5] <= pv <= planes[k, 6]
            else:
                px = pos[i, 0] - dt * vel[i, 0] * (1.0 - f) - planes[k, 3]
                py = pos[i, 1] - dt * vel[i, 1] * (1.0 - f) - planes[k, 4]
                inside = px * px + py * py <= planes[k, 5] * planes[k, 5]
            if inside:
                pos[i, axis] = off + (eps if old >= 0.0 else -eps)
                vel[i, axis] = 0.0
                count += 1
        for k in range(cylinders.shape[0]):
            z = pos[i, 2]
            if z < cylinders[k, 3] or z > cylinders[k, 4]:
                continue
            r = cylinders[k, 2]
            dx = pos[i, 0] - cylinders[k, 0]
            dy = pos[i, 1] - cylinders[k, 1]
            ox = dx - dt * vel[i, 0]
            oy = dy - dt * vel[i, 1]
            rn = math.sqrt(dx * dx + dy * dy)
            ro = math.sqrt(ox * ox + oy * oy)
            if (ro >= r) == (rn >= r) or rn == 0.0:
                continue
            target = r + eps if ro >= r else r - eps
            nx = dx / rn
            ny = dy / rn
            pos[i, 0] = cylinders[k, 0] + nx * target
            pos[i, 1] = cylinders[k, 1] + ny * target
            vn = vel[i, 0] * nx + vel[i, 1] * ny
            vel[i, 0] -= vn * nx
            vel[i, 1] -= vn * ny
            count += 1
    return count
