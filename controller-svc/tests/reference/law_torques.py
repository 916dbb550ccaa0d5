#!/usr/bin/env python3
"""The torques `controller-svc/src/control/law.rs`'s tests pin, computed from MODEL.md's formulas alone
(plain Python, no ftc code): tau = M (qdd_d + ff + K1 sat(S) - phi_hat) + H, per law and guard.

Run: python3 controller-svc/tests/reference/law_torques.py   (prints one line per case)
"""

E = [1e-4, -0.02, 0.005]
ED = [0.2, 3.0, -0.3]
QDD = [0.5, -0.1, 0.2]
PHI = [3.0, -1.0, 0.5]
M = [[2.0, 0.5, 0.0], [0.5, 3.0, 0.2], [0.0, 0.2, 1.5]]
H = [1.0, -2.0, 0.5]
K1 = [80.0, 80.0, 110.0]
LAYER = 1.7  # boundary layer lambda of sat(S), Eq. 38
DT = 0.002


def sign(x):
    return (x > 0) - (x < 0)


def pw(x, lam):
    """[x]^lam = |x|^lam sign(x) (Definition 1)."""
    return abs(x) ** lam * sign(x)


def g(x, xd, lam, u_s, guard):
    """The singular term lam |x|^(lam-1) xd made finite (MODEL.md, two readings)."""
    if guard == "power":
        gain = u_s if x == 0 else min(abs(x) ** (lam - 1), u_s)
        return lam * gain * xd
    if xd == 0:
        return 0.0
    v = float("inf") if x == 0 else lam * abs(x) ** (lam - 1) * xd
    return max(-u_s, min(u_s, v))


def sat(s):
    return sign(s) if abs(s) >= LAYER else s / LAYER


def sync(v, psi=2.0):
    """eps = T v, Eq. 11-13, cyclic, psi equal on every joint."""
    n = len(v)
    return [(1 + psi * psi) * v[i] - psi * v[(i + 1) % n] - psi * v[(i - 1) % n] for i in range(n)]


def torque(ff, s):
    a = [QDD[i] + ff[i] + K1[i] * sat(s[i]) - PHI[i] for i in range(3)]
    return [sum(M[i][j] * a[j] for j in range(3)) + H[i] for i in range(3)]


def baseline(guard, c=7.0, lam=0.5, u_s=10.0):
    s = [ED[i] + c * pw(E[i], lam) for i in range(3)]
    ff = [c * g(E[i], ED[i], lam, u_s, guard) for i in range(3)]
    return torque(ff, s)


def s_tsmc2(guard, c=7.0, lam=0.5, u_s=3.0):
    eps, epsd = sync(E), sync(ED)
    s = [ED[i] + c * pw(eps[i], lam) for i in range(3)]
    ff = [c * g(eps[i], epsd[i], lam, u_s, guard) for i in range(3)]
    return torque(ff, s)


def s_tsmc1(guard, alpha=1.0, beta=0.5, lam=0.5, u_s=3.0, gamma=7.0, integral=(0.001, -0.002, 0.0005)):
    eps, epsd = sync(E), sync(ED)
    big_e = [alpha * E[i] + beta * integral[i] for i in range(3)]
    big_ed = [alpha * ED[i] + beta * pw(eps[i], lam) for i in range(3)]
    s = [big_ed[i] + gamma * pw(big_e[i], lam) for i in range(3)]
    ff = [
        beta / alpha * g(eps[i], epsd[i], lam, u_s, guard) + gamma / alpha * g(big_e[i], big_ed[i], lam, u_s, guard)
        for i in range(3)
    ]
    after = [integral[i] + DT * pw(eps[i], lam) for i in range(3)]
    return torque(ff, s), after


if __name__ == "__main__":
    for guard in ("power", "product"):
        print("baseline", guard, baseline(guard))
        print("s-tsmc2", guard, s_tsmc2(guard))
        tau, after = s_tsmc1(guard)
        print("s-tsmc1", guard, tau, "integral after", after)
