"""Cost of one evaluation of the contact law (geodem.contact.hertz_mindlin), sticking against sliding.

16 000 bead–bead contacts (overlap 10 µm, random normals) are evaluated in one serial loop, their
tangential history carried from call to call. A chosen fraction of them, at random places, has a
tangential velocity large enough to slide at every call (the spring passes the Coulomb cap); the
others stick. Prints ns per contact evaluation for each fraction, best of the rounds.

    python benchmarks/contact_law.py --rounds 3
"""

import argparse
import json
import math
import time

import numpy as np
import taichi as ti  # initialised through geodem.init in main

M = 16000  # contacts
FRACTIONS = (0.0, 0.2, 0.5)


def main(argv=None) -> None:
    ap = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    ap.add_argument("--rounds", type=int, default=3)
    ap.add_argument("--reps", type=int, default=50, help="calls timed per round and fraction")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)

    import geodem

    geodem.init(threads=1)

    from geodem.config import MaterialConfig
    from geodem.contact import hertz_mindlin, pair_law

    r = 0.007
    mat = MaterialConfig()
    mass = mat.density_kg_m3 * 4.0 / 3.0 * math.pi * r**3
    law = pair_law(mat, mat, r_star=0.5 * r, m_star=0.5 * mass)
    vec = ti.types.vector(3, ti.f32)
    normal, overlap, v_rel, shear, acc = (ti.field(vec, M), ti.field(ti.f32, M), ti.field(vec, M),
                                          ti.field(vec, M), ti.field(vec, M))

    @ti.kernel
    def evaluate(reps: ti.i32):
        ti.loop_config(serialize=True)
        for _ in range(reps):
            for i in range(M):
                f, t, s = hertz_mindlin(normal[i], overlap[i], v_rel[i], ti.Vector([0.0, 0.0, 0.0]), shear[i], r, 1e-4,
                                        law)
                shear[i] = s
                acc[i] += f + t

    rng = np.random.default_rng(0)
    n = rng.normal(size=(M, 3))
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    normal.from_numpy(n.astype(np.float32))
    overlap.from_numpy(np.full(M, 1e-5, np.float32))

    def prepare(frac: float) -> None:
        vt = rng.normal(size=(M, 3))
        vt -= (vt * n).sum(axis=1, keepdims=True) * n
        slide = rng.random(M) < frac
        v_rel.from_numpy((vt * np.where(slide, 1.0, 1e-6)[:, None]).astype(np.float32))  # m/s
        shear.from_numpy(np.zeros((M, 3), np.float32))

    prepare(0.2)
    evaluate(1)
    ti.sync()
    best = {f: math.inf for f in FRACTIONS}
    for _ in range(args.rounds):
        for frac in FRACTIONS:
            prepare(frac)
            evaluate(2)  # the sliding ones reach the cap
            ti.sync()
            t0 = time.perf_counter()
            evaluate(args.reps)
            ti.sync()
            best[frac] = min(best[frac], (time.perf_counter() - t0) / (args.reps * M) * 1e9)
    if args.json:
        print(json.dumps({"ns_per_contact": {str(f): v for f, v in best.items()}}))
    else:
        print("ns per contact evaluation (one thread): "
              + ", ".join(f"{f:.0%} sliding {v:.1f}" for f, v in best.items()))


if __name__ == "__main__":
    main()
