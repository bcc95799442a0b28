"""How much of DFSPH's Jacobi passes an active set could skip on the fountain (docs/speed.md,
*Twenty-sixth session*; the patch that tried it: ``patches/active_set.patch``).

    python docs/experiments/active_set.py

The fountain after one lifetime (``states.fountain()``) and 30 steps: how many particles have a
divergence-solve stiffness (``kappa_v``) or a constant-density one (``kappa``) above 0, how many are
one of them or a neighbour of one (the particles a correction pass changes), and within two hops (those
whose error the next error pass must find again).
"""
from __future__ import annotations

import numpy as np
from states import fountain


def main() -> None:
    sim = fountain()
    for _ in range(30):
        sim.step()
    s, n, nl = sim.solver, sim.pool.n, sim.neighbours

    def spread(mask):
        out = mask.copy()
        for i in range(n):
            out[i] = mask[i] or mask[nl.nbr[i, :nl.count[i]]].any()
        return out

    for name, k in (("kappa_v (divergence)", s.kappa_v[:n]), ("kappa (constant density)", s.kappa[:n])):
        hot = k > 0
        one = spread(hot)
        print(f"{name}: {hot.sum()} of {n} particles above 0, {one.sum()} with a neighbour that is (or themselves), "
              f"{spread(one).sum()} within two hops")


if __name__ == "__main__":
    main()
