"""The particle pool: compact rows, reorder by permutation, retirement to a FIFO free list, snapshots."""
import numpy as np

from fountain_sim.sph.state import BLOCK, EMITTED, ParticleState


def filled(n=10, capacity=16):
    pool = ParticleState(capacity)
    pool.append_block(np.arange(3 * n, dtype=float).reshape(n, 3), np.full(n, 2.0), BLOCK)
    return pool


def test_reorder_permutes_every_field_together():
    pool = filled()
    extra = pool.add_field("kappa")
    extra[:10] = np.arange(10) * 10.0
    order = np.array([9, 3, 0, 1, 2, 4, 5, 6, 7, 8])
    pool.reorder(order)
    assert np.array_equal(pool.arrays["id"][:10], order)
    assert np.array_equal(pool.arrays["position"][:10, 0], order * 3.0)
    assert np.array_equal(pool.arrays["kappa"][:10], order * 10.0)


def test_retired_ids_are_reused_first_in_fifo_order():
    pool = filled()
    pool.remove_rows(np.array([7, 2]))
    assert pool.n == 8 and sorted(pool.arrays["id"][:8].tolist()) == [0, 1, 3, 4, 5, 6, 8, 9]
    assert list(pool.free_ids) == [7, 2]
    assert pool.arrays["id"][pool.append((0, 0, 0), (0, 0, 1), 1.0, EMITTED)] == 7
    assert pool.arrays["id"][pool.append((0, 0, 0), (0, 0, 1), 1.0, EMITTED)] == 2
    assert pool.arrays["id"][pool.append((0, 0, 0), (0, 0, 1), 1.0, EMITTED)] == 10


def test_expiry_only_ages_out_emitted_particles():
    pool = filled(4)
    pool.append((0, 0, 0), (0, 0, 1), 1.0, EMITTED)
    pool.arrays["age"][:5] = 10.0
    assert pool.expired_rows(1.0).tolist() == [4]


def test_snapshot_restore_and_grow():
    pool = filled()
    snap = pool.snapshot()
    pool.arrays["position"][:10] += 1.0
    pool.remove_rows(np.array([5]))
    pool.restore(snap)
    assert pool.n == 10 and np.array_equal(pool.arrays["position"][:10, 0], np.arange(10) * 3.0)
    pool.grow(40)
    assert pool.capacity == 40 and np.array_equal(pool.arrays["id"][:10], np.arange(10))
