"""Per-step invariants of a simulation that behaves: what the stability suite checks after every step.

- every position and velocity is finite;
- every particle is inside the domain, and the last-resort clamp never acted (walls hold on their own;
  ``clamp=False`` where fluid is meant to rest on a bare domain face);
- energy stays within its budget: kinetic + potential + internal (elastic) energy may not exceed the
  initial energy plus what emitted particles brought in plus what a live gravity or stiffness change
  put in, by more than ``rel_tol`` of that budget plus ``abs_tol`` [J]. The slack covers the O(dt)
  energy error of symplectic Euler; walls, viscosity and recycling only remove energy;
- the density error (largest rho/rho0 - 1 over the particles) stays under ``density_bound``.

Potential energy is measured from the domain corner lowest along gravity, so every term is >= 0 and
removing a particle (recycling, a max_count cut) can only lower the total.
"""
from __future__ import annotations

from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:  # pragma: no cover
    from .simulation import Simulation


class InvariantError(AssertionError):
    """An invariant failed; the message names it, the step and the offending numbers."""


def refresh_density(sim: "Simulation") -> None:
    """Density of the current positions (a step leaves that of its start). Harmless to the run: the
    next step sorts the particles and computes density again first; it reorders the rows."""
    if sim.uses_grid:
        sim.update_neighbours()
        sim.compute_density()


def internal_energy(sim: "Simulation", rows=slice(None)) -> float:
    """Elastic energy [J] of a weakly compressible fluid, sum_i m_i e(rho_i) with de = p / rho^2 drho:
    e = B (rho^6 / (6 rho0^7) + 1/rho - 7 / (6 rho0)) for Tait (gamma 7), B (ln(rho/rho0)/rho0 + 1/rho - 1/rho0)
    for the linear law; 0 where p is clamped (rho < rho0) and for solvers without an equation of state.
    Uses the density as it is: call ``refresh_density`` first."""
    v = sim.values
    if sim.solver.name != "wcsph" or not sim.uses_grid or sim.pool.n == 0:
        return 0.0
    a, n = sim.pool.arrays, sim.pool.n
    rho0, b = v["fluid.rest_density"], v["fluid.stiffness"]
    rho = np.maximum(a["density"][:n][rows], 1e-9 * rho0)
    if v["fluid.eos"] == "tait":
        e = b * (rho ** 6 / (6.0 * rho0 ** 7) + 1.0 / rho - 7.0 / (6.0 * rho0))
    else:
        e = b * (np.log(rho / rho0) / rho0 + 1.0 / rho - 1.0 / rho0)
    if v["fluid.clamp_negative_pressure"]:
        e = np.where(rho < rho0, 0.0, e)
    return float(np.dot(a["mass"][:n][rows], e))


def gravity_of(sim: "Simulation") -> np.ndarray:
    return np.asarray(sim.values.get("gravity", (0.0, 0.0, 0.0)), dtype=np.float64)


def energies(sim: "Simulation", rows=slice(None), gravity=None) -> tuple[float, float]:
    """(kinetic, potential) energy [J] of the alive particles (or of ``rows`` of them), the potential one
    under ``gravity`` [m/s^2] (default: the simulation's)."""
    a, n = sim.pool.arrays, sim.pool.n
    m = a["mass"][:n][rows]
    v = a["velocity"][:n][rows]
    x = a["position"][:n][rows]
    g = gravity_of(sim) if gravity is None else np.asarray(gravity, dtype=np.float64)
    ref = np.where(g < 0.0, sim.lo, sim.hi)  # the corner lowest along g: potential energy >= 0 in the domain
    kinetic = 0.5 * float(np.dot(m, np.einsum("ij,ij->i", v, v)))
    potential = float(np.dot(m, (x - ref) @ -g))
    return kinetic, potential


class Invariants:
    """Checks a simulation after each step; call ``check()`` after every ``sim.step()``."""

    def __init__(self, sim: "Simulation", density_bound: float = 0.1, rel_tol: float = 0.02, abs_tol: float = 1e-3,
                 energy: bool = True, clamp: bool = True):
        self.sim = sim
        self.density_bound = density_bound
        self.rel_tol = rel_tol
        self.abs_tol = abs_tol
        self.energy = energy
        self.clamp = clamp  # False where fluid rests on a bare domain face (the clamp is its only wall)
        refresh_density(sim)
        #: the energy the fluid may have [J]
        self.budget = self.total_energy()
        self.initial_energy = self.budget
        self.clamp_start = sim.clamp_count
        self._emitted = sim.emitted
        self.worst_density_error = 0.0
        self.worst_energy_ratio = 0.0
        self.checks = 0

    def total_energy(self) -> float:
        """Kinetic + potential + internal energy [J]."""
        kinetic, potential = energies(self.sim)
        return kinetic + potential + internal_energy(self.sim)

    def changed(self, key: str, old_value) -> None:
        """Call right after ``sim.set(key, ...)``: a gravity or stiffness change moves the potential or
        internal energy of every particle at once, by this known amount, which the budget takes in."""
        values = self.sim.values
        new_value = values[key]
        values[key] = old_value
        before = self.total_energy()
        values[key] = new_value
        self.budget += self.total_energy() - before

    def _emission_internal_energy(self, fresh: np.ndarray) -> float:
        """Internal energy the particles in ``fresh`` added where they appeared [J]: their own, and what
        their mass adds to their neighbours' density (a jet leaves the nozzle half a spacing apart).
        Found exactly, as the internal energy with them minus that with their mass set to zero."""
        sim = self.sim
        if sim.solver.name != "wcsph":
            return 0.0
        a, n = sim.pool.arrays, sim.pool.n
        with_them = internal_energy(sim)
        mass, density = a["mass"][:n], a["density"][:n]
        kept_mass, kept_density = mass[fresh].copy(), density.copy()
        mass[fresh] = 0.0
        sim.compute_density()
        without = internal_energy(sim, ~fresh)
        mass[fresh] = kept_mass
        density[:] = kept_density
        return with_them - without

    def _fail(self, what: str) -> None:
        s = self.sim
        raise InvariantError(f"step {s.step_index} (t={s.time:.6g} s): {what}")

    def check(self) -> None:
        sim = self.sim
        self.checks += 1
        if self.energy:
            refresh_density(sim)
        a, n = sim.pool.arrays, sim.pool.n
        pos, vel = a["position"][:n], a["velocity"][:n]
        if not (np.isfinite(pos).all() and np.isfinite(vel).all()):
            self._fail(f"{int((~np.isfinite(pos)).any(1).sum() + (~np.isfinite(vel)).any(1).sum())} "
                       "particles have non-finite positions or velocities")
        outside = ((pos < sim.lo) | (pos > sim.hi)).any(1)
        if outside.any():
            self._fail(f"{int(outside.sum())} particles outside the domain, e.g. {pos[outside][0].tolist()}")
        if self.clamp and sim.clamp_count != self.clamp_start:
            self._fail(f"the domain clamp acted {sim.clamp_count - self.clamp_start} times "
                       "(a wall let particles through)")
        if sim.uses_grid and n:
            error = float(np.max(a["density"][:n])) / sim.values["fluid.rest_density"] - 1.0
            self.worst_density_error = max(self.worst_density_error, error)
            if error > self.density_bound:
                self._fail(f"density error {error:.4g} exceeds the bound {self.density_bound:g}")
        if not self.energy:
            return
        fresh = a["age"][:n] == 0.0  # emitted in this step: they bring their energy with them
        if sim.emitted != self._emitted and fresh.any():
            self.budget += sum(energies(sim, fresh)) + self._emission_internal_energy(fresh)
        self._emitted = sim.emitted
        kinetic, potential = energies(sim)
        total = kinetic + potential + internal_energy(sim)
        allowed = self.budget * (1.0 + self.rel_tol) + self.abs_tol
        self.worst_energy_ratio = max(self.worst_energy_ratio, total / allowed)
        if total > allowed:
            self._fail(f"energy {total:.6g} J (kinetic {kinetic:.4g} J) exceeds the budget {self.budget:.6g} J "
                       f"x (1 + {self.rel_tol:g}) + {self.abs_tol:g} J")

    def summary(self) -> str:
        return (f"{self.checks} checks, worst density error {self.worst_density_error:.4g}, worst energy / "
                f"allowed {self.worst_energy_ratio:.4g}")
