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


def test_reorder_and_retire_carry_fields_of_any_type_added_at_any_time():
    """The pool gathers its fields in groups of one type (one compiled call per reorder) and any other
    field on its own: a float32 field, an integer field of two columns, a field added after the first
    reorder and a pool grown in between all move with their rows, in reorder and in retirement."""
    pool = filled()
    odd = pool.add_field("odd", (), np.float32)
    odd[:10] = np.arange(10)
    order = np.array([9, 3, 0, 1, 2, 4, 5, 6, 7, 8])
    pool.reorder(order)
    pair = pool.add_field("pair", (2,), np.int32)
    pair[:10] = np.stack([pool.arrays["id"][:10], -pool.arrays["id"][:10]], 1)
    late = pool.add_field("late")
    late[:10] = 0.5 * pool.arrays["id"][:10]
    pool.grow(32)
    pool.reorder(np.arange(10)[::-1].copy())
    ids = pool.arrays["id"][:10]
    assert np.array_equal(ids, order[::-1])
    for name, want in (("odd", ids), ("position", 3.0 * ids), ("late", 0.5 * ids)):
        got = pool.arrays[name][:10]
        assert np.array_equal(got[:, 0] if got.ndim == 2 else got, want), name
    assert np.array_equal(pool.arrays["pair"][:10], np.stack([ids, -ids], 1))
    pool.remove_rows(np.array([6, 1]))
    ids = pool.arrays["id"][:8]
    assert sorted(ids.tolist()) == sorted(set(order.tolist()) - set(order[::-1][[6, 1]].tolist()))
    assert np.array_equal(pool.arrays["odd"][:8], ids) and np.array_equal(pool.arrays["late"][:8], 0.5 * ids)
    assert np.array_equal(pool.arrays["position"][:8, 0], 3.0 * ids)
    assert np.array_equal(pool.arrays["pair"][:8], np.stack([ids, -ids], 1))
