"""Fit the polynomial coefficients of jaxrot's vectorised sin/cos and atan.

XLA:CPU calls a scalar libm routine for `sin`, `cos` and `atan2` (4-13 ns an element,
against 0.4 ns for a multiply), so `jaxrot._numerics._trig` evaluates them as polynomials that
XLA vectorises. This script computes those polynomials, in 50-digit decimal arithmetic:

    sin(r)  = r + r^3 S(r^2)            |r| <= R = (pi/4)(1 + 2^-8)
    cos(r)  = 1 - r^2/2 + r^4 C(r^2)    |r| <= R
    atan(t) = t + t^3 A(t^2)            |t| <= T = tan(pi/8)(1 + 2^-8)

each the minimax (Remez exchange, Remez 1934) approximation of the function's *relative*
error on a grid of 1200 points of u = r^2 (t^2). The margin 2^-8 covers reduced arguments
that land just outside pi/4 (tan(pi/8)) after rounding. It prints the coefficients and
the largest approximation error relative to one ulp of each dtype (excluding the rounding
of the evaluation, which tests/test_numerics.py measures). Run it with
`python tools/fit_polynomials.py`; it needs only the standard library.
"""

from __future__ import annotations

from decimal import Decimal, getcontext

getcontext().prec = 50
D = Decimal
PI = D("3.14159265358979323846264338327950288419716939937510582097494")
MARGIN = 1 + D(2) ** -8
TINY = D(10) ** -48


def _series(u, term):
    """sum_{n >= 0} term(n) u^n, summed until the terms drop below 1e-48."""
    total, power, n = D(0), D(1), 0
    while True:
        t = term(n) * power
        total += t
        if n > 2 and abs(t) < TINY:
            return total
        power *= u
        n += 1


def _factorial(n):
    out = 1
    for k in range(2, n + 1):
        out *= k
    return D(out)


def _sqrt(u):
    return u.sqrt()


# Targets as power series in u, so that nothing cancels near u = 0:
#   S(u) = (sin r - r)/r^3 = sum_{n>=0} (-1)^(n+1) u^n / (2n+3)!
#   C(u) = (cos r - 1 + r^2/2)/r^4 = sum_{n>=0} (-1)^n u^n / (2n+4)!
#   A(u) = (atan t - t)/t^3 = sum_{n>=0} (-1)^(n+1) u^n / (2n+3)
# and the weights that turn the error of the polynomial into the relative error of the
# function: sin: u / (sin r / r), cos: u^2 / cos r, atan: u / (atan t / t).
def _sin_target(u):
    return _series(u, lambda n: (-1) ** (n + 1) / _factorial(2 * n + 3))


def _sin_weight(u):
    return u / _series(u, lambda n: (-1) ** n / _factorial(2 * n + 1))


def _cos_target(u):
    return _series(u, lambda n: (-1) ** n / _factorial(2 * n + 4))


def _cos_weight(u):
    return u * u / _series(u, lambda n: (-1) ** n / _factorial(2 * n))


def _atan_target(u):
    return _series(u, lambda n: D((-1) ** (n + 1)) / (2 * n + 3))


def _atan_weight(u):
    return u / _series(u, lambda n: D((-1) ** n) / (2 * n + 1))


def _cos_pi(k, n):
    return _series(-((PI * k / n) ** 2), lambda j: 1 / _factorial(2 * j))


def solve(a, b):
    """Gaussian elimination with partial pivoting."""
    n = len(b)
    m = [row[:] + [bb] for row, bb in zip(a, b, strict=True)]
    for i in range(n):
        p = max(range(i, n), key=lambda r: abs(m[r][i]))
        m[i], m[p] = m[p], m[i]
        for r in range(n):
            if r != i:
                f = m[r][i] / m[i][i]
                m[r] = [x - f * y for x, y in zip(m[r], m[i], strict=True)]
    return [m[i][n] / m[i][i] for i in range(n)]


def poly(coef, u):
    acc = D(0)
    for c in reversed(coef):
        acc = acc * u + c
    return acc


def remez(target, weight, umax, degree, points=1200, iterations=30):
    """Minimax polynomial P of `degree` for max |weight(u) (P(u) - target(u))| on a grid
    of `points` Chebyshev-distributed u in (0, umax]. Returns (coefficients, max error)."""
    grid = [umax * (1 - _cos_pi(k, points)) / 2 for k in range(1, points + 1)]
    g = [target(u) for u in grid]
    w = [weight(u) for u in grid]
    m = degree + 2
    ref = [round(i * (points - 1) / (m - 1)) for i in range(m)]
    coef, worst = None, None
    for _ in range(iterations):
        rows = [
            [grid[i] ** j for j in range(degree + 1)] + [D((-1) ** s) / w[i]]
            for s, i in enumerate(ref)
        ]
        sol = solve(rows, [g[i] for i in ref])
        coef, level = sol[:-1], abs(sol[-1])
        err = [wi * (poly(coef, u) - gi) for u, gi, wi in zip(grid, g, w, strict=True)]
        worst = max(abs(e) for e in err)
        if worst <= level * (1 + D(10) ** -9):
            break
        # New reference: the largest |err| in each run of one sign, then the m largest
        # consecutive alternating extrema.
        runs, start = [], 0
        for i in range(1, points + 1):
            if i == points or (err[i] >= 0) != (err[start] >= 0):
                runs.append(max(range(start, i), key=lambda j: abs(err[j])))
                start = i
        while len(runs) > m:
            # Drop the smaller end, which keeps the alternation.
            if abs(err[runs[0]]) < abs(err[runs[-1]]):
                runs.pop(0)
            else:
                runs.pop()
        if len(runs) < m:
            break
        ref = runs
    return coef, worst


DEGREES = {
    "float32": {"sin": 2, "cos": 2, "atan": 4},
    "float64": {"sin": 5, "cos": 5, "atan": 10},
}


def fit_all():
    """`{dtype: {name: (coefficients, max relative error in ulps)}}` for every polynomial."""
    rmax = (PI / 4 * MARGIN) ** 2
    tmax = ((_sqrt(D(2)) - 1) * MARGIN) ** 2  # tan(pi/8) = sqrt(2) - 1
    specs = {
        "sin": (_sin_target, _sin_weight, rmax),
        "cos": (_cos_target, _cos_weight, rmax),
        "atan": (_atan_target, _atan_weight, tmax),
    }
    ulp = {"float32": D(2) ** -23, "float64": D(2) ** -52}
    out = {}
    for dtype, degs in DEGREES.items():
        out[dtype] = {}
        for name, (target, weight, umax) in specs.items():
            coef, err = remez(target, weight, umax, degs[name])
            out[dtype][name] = (tuple(float(c) for c in coef), float(err / ulp[dtype]))
    return out


def main():
    for dtype, fits in fit_all().items():
        for name, (coef, err) in fits.items():
            print(f"{dtype} {name} degree {len(coef) - 1}: max relative error {err:.3g} ulp")
            print("    (" + ", ".join(repr(c) for c in coef) + ")")


if __name__ == "__main__":
    main()
