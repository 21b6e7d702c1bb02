#!/usr/bin/env python3
"""Regenerates the reference forces in this folder from the closed forms of physics.md.

Independent of the Rust code: the lubrication forces come from the full 12x12 resistance
matrix R assembled block by block as physics.md §2 states it (not from the vector form the
kernels use), the equal-bead cases from the printed equal-bead law, and the contact forces
from the spring-dashpot law with the damping ratio solved by bisection on the exact clipped
oscillator. Run it only when a force law changes on purpose:

    python3 tests/reference/generate.py
"""
import json, math, os

HERE = os.path.dirname(os.path.abspath(__file__))


def cross(a, b):
    return [a[1]*b[2]-a[2]*b[1], a[2]*b[0]-a[0]*b[2], a[0]*b[1]-a[1]*b[0]]


def dot(a, b):
    return sum(x*y for x, y in zip(a, b))


def sub(a, b):
    return [x-y for x, y in zip(a, b)]


def scale(s, a):
    return [s*x for x in a]


def unit(a):
    n = math.sqrt(dot(a, a))
    return [x/n for x in a]


def mat_zero():
    return [[0.0]*3 for _ in range(3)]


def mat_add(*ms):
    out = mat_zero()
    for m in ms:
        for i in range(3):
            for j in range(3):
                out[i][j] += m[i][j]
    return out


def mat_scale(s, m):
    return [[s*x for x in row] for row in m]


def transpose(m):
    return [[m[j][i] for j in range(3)] for i in range(3)]


def outer(a, b):
    return [[a[i]*b[j] for j in range(3)] for i in range(3)]


def eye():
    return [[1.0 if i == j else 0.0 for j in range(3)] for i in range(3)]


def skew(m):
    # [m]x w = m x w
    return [[0.0, -m[2], m[1]], [m[2], 0.0, -m[0]], [-m[1], m[0], 0.0]]


def lubrication_matrix(a, b, h, h_in, x1, x2, eta, v1, v2, w1, w2):
    """[F1, F2, T1, T2] = -eta R [v1, v2, w1, w2] with R assembled as in physics.md."""
    r = math.sqrt(dot(sub(x2, x1), sub(x2, x1)))
    m = unit(sub(x2, x1))  # from 1 to 2
    lam = b / a
    hc = max(h, h_in)
    xi = 2.0 * hc / (a + b)
    L = math.log(1.0 / xi)
    g1 = 2*lam**2/(1+lam)**3
    g2 = lam*(1+7*lam+lam**2)/(5*(1+lam)**3)
    XA = 6*math.pi*a*(g1/xi + g2*L)
    YA = 6*math.pi*a*4*lam*(2+lam+2*lam**2)/(15*(1+lam)**3)*L
    f = lambda l: -l*(4+l)/(5*(1+l)**2)
    YB11 = 4*math.pi*a**2*f(lam)*L
    YB21 = 4*math.pi*b**2*f(1/lam)*L
    YB12, YB22 = -YB11, -YB21
    YC11 = 8*math.pi*a**3*2*lam/(5*(1+lam))*L
    li = 1/lam
    YC22 = 8*math.pi*b**3*2*li/(5*(1+li))*L
    YC12 = math.pi*(a+b)**3*4*lam**2/(5*(1+lam)**4)*L
    P = outer(m, m)
    Q = mat_add(eye(), mat_scale(-1, P))
    A11 = mat_add(mat_scale(XA, P), mat_scale(YA, Q))
    A22 = A11
    A12 = mat_scale(-1, A11)
    B = lambda yb: mat_scale(-yb, skew(m))
    B11, B12, B21, B22 = B(YB11), B(YB12), B(YB21), B(YB22)
    C11, C12, C22 = mat_scale(YC11, Q), mat_scale(YC12, Q), mat_scale(YC22, Q)
    rows = [[A11, A12, transpose(B11), transpose(B21)],
            [A12, A22, transpose(B12), transpose(B22)],
            [B11, B12, C11, C12],
            [B21, B22, C12, C22]]
    U = [v1, v2, w1, w2]
    out = []
    for br in rows:
        acc = [0.0, 0.0, 0.0]
        for blk, u in zip(br, U):
            for i in range(3):
                acc[i] += sum(blk[i][j]*u[j] for j in range(3))
        out.append(scale(-eta, acc))
    return out  # F1, F2, T1, T2


def equal_law(a, h, h_in, n, eta, vi, vj, wi, wj):
    """The printed equal-bead law of physics.md (n from j to i)."""
    xi = max(h, h_in)/a
    L = math.log(1/xi)
    u = sub(vi, vj)
    un = dot(u, n)
    ut = sub(u, scale(un, n))
    wsum = [x+y for x, y in zip(wi, wj)]
    F = [-6*math.pi*eta*a*(1/(4*xi)+9/40*L)*un*n[k]
         - math.pi*eta*a*L*(ut[k] - a*cross(wsum, n)[k]) for k in range(3)]
    q = lambda w: sub(w, scale(dot(w, n), n))
    ti = [math.pi*eta*a**2*L*cross(n, u)[k] - 8*math.pi*eta*a**3*L*(q(wi)[k]/5 + q(wj)[k]/20)
          for k in range(3)]
    tj = [math.pi*eta*a**2*L*cross(scale(-1, n), scale(-1, u))[k]
          - 8*math.pi*eta*a**3*L*(q(wj)[k]/5 + q(wi)[k]/20) for k in range(3)]
    return F, ti, tj


def clipped(zeta):
    wd = math.sqrt(1-zeta**2)
    theta = math.pi - math.atan2(2*zeta*wd, 1-2*zeta**2)
    ts = theta/wd
    e = -math.exp(-zeta*ts)*(math.cos(theta) - zeta/wd*math.sin(theta))
    return e, ts


def zeta_for(e):
    lo, hi = 0.0, 0.999999
    for _ in range(200):
        mid = 0.5*(lo+hi)
        if clipped(mid)[0] > e:
            lo = mid
        else:
            hi = mid
    return 0.5*(lo+hi)


def hooke_kn(E, nu, vc, r_eff, m_eff, wall):
    y = E/(1-nu**2) if wall else E/(2*(1-nu**2))
    sr = math.sqrt(r_eff)
    return 16/15*sr*y*(15*m_eff*vc**2/(16*sr*y))**0.2


def cases_lubrication():
    eta = 0.7
    cases = []
    configs = [
        # a, b, h/((a+b)), direction, v1, v2, w1, w2
        (0.9e-3, 0.9e-3, 0.01, [1, 0, 0], [-0.3, 0.1, 0.0], [0.2, -0.05, 0.1], [10, 0, 5], [0, -20, 0]),
        (0.9e-3, 0.9e-3, 0.0005, [0.6, 0.8, 0], [0.1, 0.2, 0.3], [0, 0, 0], [0, 0, 0], [30, 0, 0]),
        (0.9e-3, 0.45e-3, 0.02, [0, 0.6, 0.8], [0.5, 0, 0], [0, 0.4, -0.1], [0, 7, 0], [-3, 2, 1]),
        (0.6e-3, 1.2e-3, 0.004, [1, 1, 1], [0, 0, -0.2], [0.1, 0.1, 0.1], [5, 5, 0], [0, 0, 9]),
        (1.0e-3, 1.9e-3, 0.03, [-1, 0.2, 0.4], [0.3, -0.2, 0.1], [-0.1, 0.0, 0.4], [1, -2, 3], [4, 0, -1]),
    ]
    for a, b, hrel, d, v1, v2, w1, w2 in configs:
        d = unit(d)
        h = hrel*(a+b)
        h_in = 0.001*(a+b)
        r = a + b + h
        x1 = [0.0, 0.0, 0.0]
        x2 = scale(r, d)  # bead 2 sits along d from bead 1
        F1, F2, T1, T2 = lubrication_matrix(a, b, h, h_in, x1, x2, eta, v1, v2, w1, w2)
        cases.append(dict(a=a, b=b, h=h, h_in=h_in, eta=eta, x1=x1, x2=x2, v1=v1, v2=v2, w1=w1, w2=w2,
                          f1=F1, f2=F2, t1=T1, t2=T2))
        if a == b:
            n = scale(-1, d)  # from 2 (j) to 1 (i)
            F, ti, tj = equal_law(a, h, h_in, n, eta, v1, v2, w1, w2)
            for k in range(3):
                assert abs(F[k]-F1[k]) <= 1e-9*max(1e-12, max(map(abs, F1))), (F, F1)
                assert abs(ti[k]-T1[k]) <= 1e-9*max(1e-15, max(map(abs, T1))), (ti, T1)
                assert abs(tj[k]-T2[k]) <= 1e-9*max(1e-15, max(map(abs, T2))), (tj, T2)
    return cases


def cases_contact():
    E, nu, vc, rho = 5e6, 0.45, 1.0, 6000.0
    cases = []
    for e, a, delta, vn in [(0.5, 0.9e-3, 2e-5, -0.3), (0.2, 0.9e-3, 5e-6, 0.1), (0.9, 0.9e-3, 1e-5, -1.0)]:
        m = rho*4/3*math.pi*a**3
        m_eff, r_eff = m/2, a/2
        kn = hooke_kn(E, nu, vc, r_eff, m_eff, False)
        zeta = zeta_for(e)
        gn = 2*zeta*math.sqrt(m_eff*kn)
        fn = max(0.0, kn*delta - gn*vn)  # vn = (v_i - v_j).n, negative when approaching
        cases.append(dict(restitution=e, radius=a, density=rho, youngs_modulus=E, poisson=nu,
                          characteristic_velocity=vc, overlap=delta, normal_velocity=vn,
                          kn=kn, gamma_n=gn, normal_force=fn))
    return cases


if __name__ == "__main__":
    with open(os.path.join(HERE, "lubrication.json"), "w") as f:
        json.dump({"source": "physics.md §2 resistance matrix R, assembled block by block",
                   "cases": cases_lubrication()}, f, indent=1)
    with open(os.path.join(HERE, "contact.json"), "w") as f:
        json.dump({"source": "physics.md §1 hooke rule, clipped spring-dashpot",
                   "cases": cases_contact()}, f, indent=1)
    print("wrote lubrication.json and contact.json")
