"""Particle state: struct of arrays in a fixed-capacity pool.

The alive particles are always the first ``n`` rows of every array (the pool stays compact), so
``views()`` are plain slices with no copy and every loop runs over ``range(n)``. Each step the
arrays are reordered by grid cell (for memory locality), so a particle's row changes; its ``id``
does not. Retired particles leave the compact range and their ids go to a FIFO free list, from
which the emitter re-launches them before creating new ones.

Fields are registered by name, so a solver can add per-particle arrays (DFSPH's stiffness
factors, warm-start values) that are reordered, retired and snapshotted like the rest.

Each field has a ring of buffer sets (three to start with). ``reorder`` gathers the current set into
a free one and makes that current, so the set it leaves is the state as it was before the step
began, untouched for as long as it is pinned: the step guard pins it instead of copying it
(``pin`` / ``activate``), and a rollback is a switch back to it.
"""
from __future__ import annotations

from collections import deque

import numpy as np
from numba import njit, prange

from .kernels import LIGHT_PARALLEL_MIN, slot

#: kind of a particle: part of an initial fluid block, or launched by an emitter (only those age out).
BLOCK = 0
EMITTED = 1


@njit(cache=True, parallel=True)
def _gather_2d(src, order, n, dst):
    if n < LIGHT_PARALLEL_MIN:
        for k in range(n):
            _gather_row(src, slot(order[k]), k, dst)
    else:
        for k in prange(n):
            _gather_row(src, slot(order[k]), k, dst)


@njit(cache=True, inline="always")
def _gather_row(src, i, k, dst):
    for a in range(src.shape[1]):
        dst[k, a] = src[i, a]


@njit(cache=True, parallel=True)
def _gather_1d(src, order, n, dst):
    if n < LIGHT_PARALLEL_MIN:
        for k in range(n):
            dst[k] = src[slot(order[k])]
    else:
        for k in prange(n):
            dst[k] = src[slot(order[k])]


@njit(cache=True, inline="always")
def _copy_row(i, k, rows_src, rows_dst, real_src, real_dst, int_src, int_dst, byte_src, byte_dst):
    """Row i of every source field into row k of its destination, for the four field groups (tuples of
    arrays of one type: float64 rows, float64, int64, int8 values; ``ParticleState.GATHER_GROUPS``)."""
    for f in range(len(rows_src)):
        src, dst = rows_src[f], rows_dst[f]
        for a in range(src.shape[1]):
            dst[k, a] = src[i, a]
    for f in range(len(real_src)):
        real_dst[f][k] = real_src[f][i]
    for f in range(len(int_src)):
        int_dst[f][k] = int_src[f][i]
    for f in range(len(byte_src)):
        byte_dst[f][k] = byte_src[f][i]


@njit(cache=True, parallel=True)
def _gather_groups(order, n, rows_src, rows_dst, real_src, real_dst, int_src, int_dst, byte_src, byte_dst):
    """dst[k] = src[order[k]] for every field of the four groups at once (``_copy_row``): one parallel
    launch per reorder instead of one per field (the 1,928-particle fountain's reorder 56-58 -> 37-38 us
    a step at 2 threads; docs/speed.md, seventeenth session). Serial below ``kernels.LIGHT_PARALLEL_MIN`` rows."""
    if n < LIGHT_PARALLEL_MIN:
        for k in range(n):
            _copy_row(slot(order[k]), k, rows_src, rows_dst, real_src, real_dst, int_src, int_dst, byte_src, byte_dst)
    else:
        for k in prange(n):
            _copy_row(slot(order[k]), k, rows_src, rows_dst, real_src, real_dst, int_src, int_dst, byte_src, byte_dst)


@njit(cache=True, inline="always")
def init_row(i, rows, real, ints, bytes_, pos, vel, mass, pid, pkind, x, y, z, vx, vy, vz, m, ident, kind):
    """Row i as a new particle: every field of the four groups (``ParticleState.field_groups``) 0, then its
    position, velocity, mass, id and kind (``ParticleState.append``, and the emitter's compiled placement)."""
    for f in range(len(rows)):
        for c in range(rows[f].shape[1]):
            rows[f][i, c] = 0.0
    for f in range(len(real)):
        real[f][i] = 0.0
    for f in range(len(ints)):
        ints[f][i] = 0
    for f in range(len(bytes_)):
        bytes_[f][i] = 0
    pos[i, 0], pos[i, 1], pos[i, 2] = x, y, z
    vel[i, 0], vel[i, 1], vel[i, 2] = vx, vy, vz
    mass[i] = m
    pid[i] = ident
    pkind[i] = kind


@njit(cache=True)
def _append_row(i, rows, real, ints, bytes_, pos, vel, mass, pid, pkind, x, y, z, vx, vy, vz, m, ident, kind):
    init_row(i, rows, real, ints, bytes_, pos, vel, mass, pid, pkind, x, y, z, vx, vy, vz, m, ident, kind)


@njit(cache=True)
def _removal_moves(remove_sorted_desc, n, src, dst):
    """Plan swap-with-last removal; returns (number of moves, new n). Rows src[k] -> dst[k]."""
    moves = 0
    for r in range(remove_sorted_desc.shape[0]):
        idx = remove_sorted_desc[r]
        last = n - 1
        if idx != last:
            src[moves] = last
            dst[moves] = idx
            moves += 1
        n -= 1
    return moves, n


@njit(cache=True)
def _apply_moves(a, src, dst, moves):
    for k in range(moves):
        a[dst[k]] = a[src[k]]


@njit(cache=True)
def _apply_moves_groups(src, dst, moves, rows, real, ints, bytes_):
    """``_apply_moves`` on every field of the four groups at once, in order (a move may carry a row an
    earlier one filled)."""
    for k in range(moves):
        _copy_row(src[k], dst[k], rows, rows, real, real, ints, ints, bytes_, bytes_)


@njit(cache=True)
def _expired(age, kind, n, lifetime, out):
    """Rows of emitted particles older than ``lifetime`` [s], in descending row order. Without a branch (each
    row is written to the next slot, which only a hit keeps): 4.8 against 8.1 us on the 1,928-particle
    fountain, called in a loop."""
    count = 0
    for k in range(n):
        i = n - 1 - k
        out[count] = i
        count += (kind[i] == EMITTED) & (age[i] > lifetime)
    return count


class ParticleState:
    """Fixed-capacity struct-of-arrays pool. ``n`` alive rows first; ``capacity`` rows in all."""

    #: name -> (trailing shape, dtype) of the built-in fields
    BASE_FIELDS = {
        "position": ((3,), np.float64),   # [m]
        "velocity": ((3,), np.float64),   # [m/s]
        "acceleration": ((3,), np.float64),  # [m/s^2], rebuilt each step
        "density": ((), np.float64),      # [kg/m^3]
        "pressure": ((), np.float64),     # [Pa]
        "mass": ((), np.float64),         # [kg]
        "age": ((), np.float64),          # [s] since (re)launch or start
        "id": ((), np.int64),
        "kind": ((), np.int8),            # BLOCK or EMITTED
    }
    #: fields the public ``sim.state`` exposes
    PUBLIC = ("position", "velocity", "density", "pressure", "age", "id")  # see Simulation.state

    def __init__(self, capacity: int):
        self.capacity = int(capacity)
        self.n = 0
        self.next_id = 0
        self.free_ids: deque[int] = deque()
        self._spec: dict[str, tuple] = {}
        self.arrays: dict[str, np.ndarray] = {}
        #: name -> one array per buffer set; ``arrays[name]`` is ``_ring[name][_current]``
        self._ring: dict[str, list[np.ndarray]] = {}
        self._current = 0
        #: pins per buffer set (one entry per set)
        self._pins = [0, 0, 0]
        #: (source set, target set) -> ``_gather_plan``
        self._plans: dict[tuple[int, int], tuple] = {}
        for name, (shape, dtype) in self.BASE_FIELDS.items():
            self.add_field(name, shape, dtype)
        self._move_src = np.zeros(self.capacity, dtype=np.int64)
        self._move_dst = np.zeros(self.capacity, dtype=np.int64)
        self._removal = np.zeros(self.capacity, dtype=np.int64)

    # ------------------------------------------------------------------ fields
    def add_field(self, name: str, shape=(), dtype=np.float64) -> np.ndarray:
        """Register a per-particle array (reordered, retired and snapshotted with the rest)."""
        if name not in self._spec:
            self._spec[name] = (tuple(shape), dtype)
            self._ring[name] = [np.zeros((self.capacity,) + tuple(shape), dtype=dtype) for _ in self._pins]
            self.arrays[name] = self._ring[name][self._current]
            self._plans.clear()
        return self.arrays[name]

    def __getattr__(self, name):
        arrays = self.__dict__.get("arrays")
        if arrays is not None and name in arrays:
            return arrays[name]
        raise AttributeError(name)

    def views(self) -> dict[str, np.ndarray]:
        """Alive rows of the public fields (views, no copy; valid until the next step)."""
        n = self.n
        return {name: self.arrays[name][:n] for name in self.PUBLIC}

    def grow(self, capacity: int) -> None:
        """Enlarge the pool (between steps only: it allocates)."""
        if capacity <= self.capacity:
            return
        for name, ring in self._ring.items():
            for k, a in enumerate(ring):  # every set, so a pinned one stays a valid state
                b = np.zeros((capacity,) + a.shape[1:], dtype=a.dtype)
                b[: a.shape[0]] = a
                ring[k] = b
            self.arrays[name] = ring[self._current]
        self._plans.clear()
        self.capacity = capacity
        self._move_src = np.zeros(capacity, dtype=np.int64)
        self._move_dst = np.zeros(capacity, dtype=np.int64)
        self._removal = np.zeros(capacity, dtype=np.int64)

    # ------------------------------------------------------------------ bulk operations
    def reorder(self, order: np.ndarray) -> None:
        """Permute the alive rows: new row k is old row order[k], gathered into a free buffer set that
        becomes current; the set left behind keeps the old state (no allocation while one is free)."""
        n = self.n
        target = self._free_set()
        groups, others = self._gather_plan(self._current, target)
        _gather_groups(order, n, *groups)
        for name in others:
            a, dst = self.arrays[name], self._ring[name][target]
            (_gather_2d if a.ndim == 2 else _gather_1d)(a, order, n, dst)
        self._switch(target)

    #: the field groups ``_gather_groups`` takes, as (ndim, dtype); the base fields fill each of them
    GATHER_GROUPS = ((2, np.dtype(np.float64)), (1, np.dtype(np.float64)), (1, np.dtype(np.int64)),
                     (1, np.dtype(np.int8)))

    def _gather_plan(self, source: int, target: int) -> tuple[tuple, list[str]]:
        """The (source, target) arrays of each of GATHER_GROUPS from buffer set ``source`` into ``target``, as
        ``_gather_groups``' arguments, and the names of fields in no group (kept until a field or a set is
        added, or the pool grows)."""
        key = (source, target)
        plan = self._plans.get(key)
        if plan is None:
            groups = []
            for ndim, dtype in self.GATHER_GROUPS:
                names = [k for k, r in self._ring.items() if r[0].ndim == ndim and r[0].dtype == dtype]
                groups += [tuple(self._ring[k][source] for k in names), tuple(self._ring[k][target] for k in names)]
            grouped = {k for k, r in self._ring.items() if (r[0].ndim, r[0].dtype) in self.GATHER_GROUPS}
            plan = self._plans[key] = (tuple(groups), [k for k in self._ring if k not in grouped])
        return plan

    def field_groups(self) -> tuple:
        """The current arrays of every field in GATHER_GROUPS, as four tuples (float64 rows, float64,
        int64, int8 values): what a compiled kernel takes to write whole rows (``_apply_moves_groups``)."""
        return self._gather_plan(self._current, self._current)[0][::2]

    def ungrouped_fields(self) -> list[str]:
        """The fields in none of GATHER_GROUPS (``field_groups`` leaves them out)."""
        return self._gather_plan(self._current, self._current)[1]

    # ------------------------------------------------------------------ buffer sets (zero-copy snapshots)
    @property
    def current_set(self) -> int:
        """Index of the buffer set ``arrays`` are."""
        return self._current

    def pin(self) -> int:
        """Keep the current set from being reordered into until ``unpin``; returns its index. It stays the
        state it is now only if nothing writes the arrays before the next ``reorder`` moves off it."""
        self._pins[self._current] += 1
        return self._current

    def unpin(self, index: int) -> None:
        self._pins[index] -= 1

    def activate(self, index: int) -> None:
        """Make buffer set ``index`` current (a rollback to a pinned set; n and ids are the caller's)."""
        self._switch(index)

    def _switch(self, index: int) -> None:
        self._current = index
        for name, ring in self._ring.items():
            self.arrays[name] = ring[index]

    def _free_set(self) -> int:
        """A set neither current nor pinned; a new one if all are taken (more pins than the guard's two)."""
        for k, pins in enumerate(self._pins):
            if k != self._current and pins == 0:
                return k
        for ring in self._ring.values():
            ring.append(np.zeros_like(ring[0]))
        self._pins.append(0)
        self._plans.clear()
        return len(self._pins) - 1

    def remove_rows(self, rows_desc: np.ndarray) -> None:
        """Retire the given rows (strictly descending); their ids join the free list."""
        self.free_ids.extend(self.arrays["id"][rows_desc].tolist())
        moves, n = _removal_moves(rows_desc, self.n, self._move_src, self._move_dst)
        if moves:
            _apply_moves_groups(self._move_src, self._move_dst, moves, *self.field_groups())
            for name in self.ungrouped_fields():
                _apply_moves(self.arrays[name], self._move_src, self._move_dst, moves)
        self.n = n

    def retire_expired(self, lifetime: float) -> int:
        """Retire the emitted particles older than ``lifetime`` [s] (``remove_rows(expired_rows(lifetime))``);
        returns how many."""
        rows = self.expired_rows(lifetime)
        if rows.size:
            self.remove_rows(rows)
        return rows.size

    def expired_rows(self, lifetime: float) -> np.ndarray:
        """Rows of emitted particles older than ``lifetime`` [s], descending."""
        count = _expired(self.arrays["age"], self.arrays["kind"], self.n, lifetime, self._removal)
        return self._removal[:count]

    def append(self, position, velocity, mass: float, kind: int) -> int:
        """Add one particle at row n, reusing the oldest free id first; returns its row."""
        i = self.n
        if i >= self.capacity:
            raise IndexError("particle pool full")
        pid = self.free_ids.popleft() if self.free_ids else self._new_id()
        a = self.arrays
        (x, y, z), (vx, vy, vz) = position, velocity
        _append_row(i, *self.field_groups(), a["position"], a["velocity"], a["mass"], a["id"], a["kind"], float(x),
                    float(y), float(z), float(vx), float(vy), float(vz), float(mass), int(pid), int(kind))
        for name in self.ungrouped_fields():
            a[name][i] = 0
        self.n = i + 1
        return i

    def append_block(self, positions: np.ndarray, masses: np.ndarray, kind: int) -> None:
        """Add particles at rest in bulk (initial fluid), with new ids."""
        k = positions.shape[0]
        i, j = self.n, self.n + k
        if j > self.capacity:
            raise IndexError("particle pool full")
        for name, a in self.arrays.items():
            a[i:j] = 0
        a = self.arrays
        a["position"][i:j] = positions
        a["mass"][i:j] = masses
        a["id"][i:j] = np.arange(self.next_id, self.next_id + k)
        a["kind"][i:j] = kind
        self.next_id += k
        self.n = j

    def _new_id(self) -> int:
        pid = self.next_id
        self.next_id += 1
        return pid

    # ------------------------------------------------------------------ snapshots (for rollback)
    def snapshot(self) -> dict:
        """Copy of the alive rows and bookkeeping (allocates; a rollback guard may keep one buffer)."""
        n = self.n
        return {"n": n, "next_id": self.next_id, "free_ids": list(self.free_ids),
                "arrays": {k: a[:n].copy() for k, a in self.arrays.items()}}

    def restore(self, snap: dict) -> None:
        n = snap["n"]
        if n > self.capacity:
            self.grow(n)
        for k, a in snap["arrays"].items():
            self.arrays[k][:n] = a
        self.n = n
        self.next_id = snap["next_id"]
        self.free_ids = deque(snap["free_ids"])
