"""Minimax coefficients of the polynomial atan kernel in core/src/ss_math.h (ATAN_C).

    python3 -m venv /tmp/remez && /tmp/remez/bin/pip install mpmath==1.3.0
    /tmp/remez/bin/python core/tools/remez_atan.py [DEGREE]     # default 9

atan(t) = t + t z P(z), z = t^2, on t in [0, tan(pi/8)] (ss_atan2_kernel reduces to that).
The Remez exchange here minimises the relative error of atan, i.e. the error of P against
(atan(sqrt z) - sqrt z) / z^(3/2) weighted by z^(3/2) / atan(sqrt z), in 50-digit arithmetic;
then it rounds the coefficients to double and measures the relative error of the rounded
polynomial (exact arithmetic, 20,000 points). That is the approximation error only; the
evaluation in double adds its rounding (about 1 ulp; core/tests measures the total against libm).
Degree 9 prints a bound of about 3.5e-17, a third of an ulp.
"""

import sys

import mpmath as mp

mp.mp.dps = 50
T = mp.tan(mp.pi / 8)
Z = T * T
LOW = Z * mp.mpf("1e-3")  # below this the weight (about z) makes the error vanish anyway


def target(z):
    t = mp.sqrt(z)
    return (mp.atan(t) - t) / (t * z)


def weight(z):
    t = mp.sqrt(z)
    return t * z / mp.atan(t)


def remez(degree, iterations=15, grid_points=3000):
    n = degree + 2
    xs = [LOW + (Z - LOW) * (1 - mp.cos(mp.pi * i / (n - 1))) / 2 for i in range(n)]
    grid = [LOW + (Z - LOW) * mp.mpf(i) / grid_points for i in range(grid_points + 1)]
    fg, wg = [target(x) for x in grid], [weight(x) for x in grid]
    for _ in range(iterations):
        a, b = mp.matrix(n, n), mp.matrix(n, 1)
        for i, x in enumerate(xs):
            for j in range(degree + 1):
                a[i, j] = x**j
            a[i, degree + 1] = (-1) ** i / weight(x)
            b[i] = target(x)
        sol = mp.lu_solve(a, b)
        coeffs = [sol[j] for j in range(degree + 1)]
        err = [(mp.polyval(coeffs[::-1], x) - fx) * wx for x, fx, wx in zip(grid, fg, wg)]
        segments, current = [], [0]
        for i in range(1, len(grid)):
            if err[i] != 0 and mp.sign(err[i]) != mp.sign(err[current[0]]):
                segments.append(current)
                current = [i]
            else:
                current.append(i)
        segments.append(current)
        points = [max(s, key=lambda i: abs(err[i])) for s in segments]
        while len(points) > n:
            points.pop(0 if abs(err[points[0]]) < abs(err[points[-1]]) else -1)
        if len(points) != n:
            sys.exit(f"remez: lost the alternation ({len(points)} extrema, {n} wanted)")
        xs = [grid[i] for i in points]
    return coeffs


def main():
    degree = int(sys.argv[1]) if len(sys.argv) > 1 else 9
    coeffs = [float(c) for c in remez(degree)]
    worst = mp.mpf(0)
    for i in range(1, 20001):
        z = Z * mp.mpf(i) / 20000
        t = mp.sqrt(z)
        approx = t + t * z * mp.polyval([mp.mpf(c) for c in coeffs[::-1]], z)
        worst = max(worst, abs(approx / mp.atan(t) - 1))
    print(f"/* atan(t) = t + t z P(z), P = sum ATAN_C[i] z^i, degree {degree}: relative error {mp.nstr(worst, 3)} */")
    body = ", ".join(repr(c) for c in coeffs)
    print(f"static const double ATAN_C[{degree + 1}] = {{{body}}};")


if __name__ == "__main__":
    main()
