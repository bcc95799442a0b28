"""The states the experiments start from (imported by the scripts beside it)."""
from __future__ import annotations


def peer(overrides: dict | None = None):
    """The peer dam break with ``fountain_bench peers``' DFSPH settings (and ``overrides``), at its start."""
    from fountain_sim.bench import peers
    from fountain_sim.sph import Simulation

    scene = peers.case_scene("dfsph")
    return Simulation(scene.with_overrides(overrides) if overrides else scene)


def peer_at(seconds: float):
    """The peer dam break after ``seconds`` of simulated time."""
    sim = peer()
    while sim.time < seconds:
        sim.step()
    return sim


def peer_rows_at(seconds: float):
    """The peer dam break after ``seconds``, with the next step's neighbour lists, densities and DFSPH
    pair rows built as the step builds them (the solves not yet run)."""
    sim = peer_at(seconds)
    sim.update_neighbours()
    sim.compute_density()
    sim.solver._buffers()
    sim.solver.pairs.update(sim)
    return sim


def fountain():
    """The DFSPH fountain with closing speeds (``fountain_bench realtime``'s 1,500-particle count) after
    one emitter lifetime, when the spray has reached its steady number."""
    from fountain_sim.bench.realtime import EMITTER_LIFETIME_S, fountain_with
    from fountain_sim.sph import Scene, Simulation

    sim = Simulation(Scene.load(str(fountain_with(1500, "dfsph", None, "closing")[0])))
    sim.advance(EMITTER_LIFETIME_S)
    return sim


def slab_layout(sim) -> tuple[int, int, int]:
    """(thickness, workers, axis) of the density pass's slabs on ``sim``'s sorted state, as
    ``NeighbourLists.density`` chooses them, for a script that calls ``_density_and_lists`` itself."""
    return sim.neighbours.slab_layout(sim.grid, sim.pool.n)


def slab_table(sim, axis: int):
    """The table ``_density_and_lists`` takes beside ``axis`` (the layers' first slots, or the runs' cuts
    for ``SLABS_RUNS``), after ``slab_layout``."""
    from fountain_sim.sph.density import SLABS_RUNS

    nl = sim.neighbours
    return nl._runs if axis == SLABS_RUNS else nl._starts
