"""Checks ftc's forward dynamics against Pinocchio's, an independent rigid-body library.

Usage: aba_pinocchio.py PLANT_SIM URDF STATES SEED. Draws STATES random (q, q̇, τ) from SEED, asks
`PLANT_SIM dynamics --urdf URDF` for q̈ by the plant's path (CRBA + Cholesky) and by ftc's
articulated-body algorithm, and compares both with `pinocchio.aba` on the model Pinocchio builds
from the same URDF (gravity (0, 0, −9.81), as MODEL.md). Prints JSON: the states, Pinocchio's
version, and the worst |Δq̈| / max(1, |q̈|) of each path.
"""
import json
import subprocess
import sys

import numpy as np
import pinocchio


def ftc(plant_sim: str, urdf: str, q, qd, tau) -> dict:
    def arg(v):
        return ",".join(repr(float(x)) for x in v)

    out = subprocess.run(
        [plant_sim, "dynamics", "--urdf", urdf, f"--q={arg(q)}", f"--qd={arg(qd)}", f"--tau={arg(tau)}"],
        check=True, capture_output=True, text=True,
    )
    return json.loads(out.stdout)


def main() -> int:
    plant_sim, urdf, states, seed = sys.argv[1], sys.argv[2], int(sys.argv[3]), int(sys.argv[4])
    model = pinocchio.buildModelFromUrdf(urdf)
    data = model.createData()
    assert model.nq == model.nv == 3, f"expected 3 revolute joints, got nq={model.nq} nv={model.nv}"
    rng = np.random.default_rng(seed)
    worst = {"qdd": 0.0, "qdd_aba": 0.0}
    for _ in range(states):
        q = rng.uniform(-np.pi, np.pi, 3)
        qd = rng.uniform(-3.0, 3.0, 3)
        tau = rng.uniform(-200.0, 200.0, 3)
        reference = pinocchio.aba(model, data, q, qd, tau).copy()
        got = ftc(plant_sim, urdf, q, qd, tau)
        scale = max(1.0, float(np.linalg.norm(reference)))
        for path in worst:
            error = float(np.linalg.norm(np.array(got[path]) - reference)) / scale
            worst[path] = max(worst[path], error)
    print(json.dumps({"states": states, "pinocchio": pinocchio.__version__, "worst_relative": worst}))
    return 0


if __name__ == "__main__":
    sys.exit(main())
