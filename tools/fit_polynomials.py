"""Fit the polynomial coefficients of jaxrot's vectorised sin/cos and atan.

XLA:CPU calls a scalar libm routine for `sin`, `cos` and `atan2` (4-13 ns an element,
against 0.4 ns for a multiply), so `jaxrot._numerics` evaluates them as polynomials that
XLA vectorises. This script computes those polynomials: a weighted least-squares fit on
Chebyshev nodes, in 60-digit decimal arithmetic, of

    sin(r)  = r + r^3 S(r^2)            |r| <= pi/4
    cos(r)  = 1 - r^2/2 + r^4 C(r^2)    |r| <= pi/4
    atan(t) = t + t^3 A(t^2)            |t| <= tan(pi/8)

weighted so that the error is relative to the function's value. It prints the
coefficients and the largest approximation error relative to one ulp of each dtype.
Run it with `python tools/fit_polynomials.py`; it needs only the standard library.
"""

from __future__ import annotations

from decimal import Decimal, getcontext

getcontext().prec = 60
D = Decimal
PI = D("3.14159265358979323846264338327950288419716939937510582097494")


def sin_d(x):
    term, total, n = x, x, 1
    while abs(term) > D(10) ** -58:
        term = -term * x * x / ((2 * n) * (2 * n + 1))
        total += term
        n += 1
    return total


def cos_d(x):
    term, total, n = D(1), D(1), 1
    while abs(term) > D(10) ** -58:
        term = -term * x * x / ((2 * n - 1) * (2 * n))
        total += term
        n += 1
    return total


def atan_d(x):
    # |x| <= 0.42: the series converges geometrically.
    term, total, n = x, x, 1
    while abs(term) > D(10) ** -58:
        term = -term * x * x
        total += term / (2 * n + 1)
        n += 1
    return total


def cos_pi(k, n):
    return cos_d(PI * k / n)


def solve(a, b):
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


def fit(target, weight, umax, degree, nodes=400):
    """Least squares for sum_j c_j u^j ~ target(u), with weights weight(u), u in (0, umax]."""
    us = [umax * (1 + cos_pi(2 * k + 1, 2 * nodes)) / 2 for k in range(nodes)]
    rows = [[u**j for j in range(degree + 1)] for u in us]
    ws = [weight(u) ** 2 for u in us]
    ata = [
        [sum(w * r[i] * r[j] for w, r in zip(ws, rows, strict=True)) for j in range(degree + 1)]
        for i in range(degree + 1)
    ]
    atb = [
        sum(w * r[i] * target(u) for w, r, u in zip(ws, rows, us, strict=True))
        for i in range(degree + 1)
    ]
    return solve(ata, atb)


def sqrt_d(u):
    return u.sqrt()


def max_rel_error(coef, fn, approx, umax, samples=2000):
    worst = D(0)
    for k in range(1, samples + 1):
        r = sqrt_d(umax * k / samples)
        exact = fn(r)
        err = abs(approx(coef, r) - exact) / abs(exact)
        worst = max(worst, err)
    return worst


def poly(coef, u):
    acc = D(0)
    for c in reversed(coef):
        acc = acc * u + c
    return acc


DEGREES = {
    "float32": {"sin": 2, "cos": 2, "atan": 4},
    "float64": {"sin": 5, "cos": 5, "atan": 9},
}


def _odd(fn, umax):
    """The spec of fn(r) = r + r^3 P(r^2) for an odd fn on |r| <= sqrt(umax)."""
    return (
        lambda u: (fn(sqrt_d(u)) - sqrt_d(u)) / (u * sqrt_d(u)),
        lambda u: u,
        umax,
        fn,
        lambda c, r: r + r**3 * poly(c, r * r),
    )


def fit_all():
    """`{dtype: {name: (coefficients, max error in half-ulps)}}` for every polynomial."""
    quarter = (PI / 4) ** 2
    t8 = (sqrt_d(D(2)) - 1) ** 2  # tan(pi/8)^2
    specs = {
        "sin": _odd(sin_d, quarter),
        "cos": (
            lambda u: (cos_d(sqrt_d(u)) - 1 + u / 2) / (u * u),
            lambda u: u * u,
            quarter,
            cos_d,
            lambda c, r: 1 - r * r / 2 + r**4 * poly(c, r * r),
        ),
        "atan": _odd(atan_d, t8),
    }
    half_ulp = {"float32": D(2) ** -24, "float64": D(2) ** -53}
    out = {}
    for dtype, degs in DEGREES.items():
        out[dtype] = {}
        for name, (target, weight, umax, fn, approx) in specs.items():
            coef = fit(target, weight, umax, degs[name])
            err = max_rel_error(coef, fn, approx, umax)
            out[dtype][name] = (tuple(float(c) for c in coef), float(err / half_ulp[dtype]))
    return out


def main():
    for dtype, fits in fit_all().items():
        for name, (coef, err) in fits.items():
            print(f"{dtype} {name} degree {len(coef) - 1}: max error {err:.3f} half-ulp")
            print("    (" + ", ".join(repr(c) for c in coef) + ")")


if __name__ == "__main__":
    main()
