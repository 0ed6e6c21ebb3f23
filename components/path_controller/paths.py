"""Reference paths for the path-following controllers (pure geometry, Python stdlib + numpy).

Every path is parameterized by its arc length s [m] and gives, at any s, the reference pose
and curvature used by eqs. (4)-(6) and (13)::

    point(s) -> (s, x_r [m], y_r [m], theta_r [rad], k_r [1/m])

with theta_r the direction of travel and k_r = d theta_r / ds (> 0 for a left turn).
:meth:`Path.project` finds the point of the path nearest to the guide point R.

Paths:

- :class:`Line`: the paper's straight line through (x0, y0) with heading theta_r; s is the
  signed distance from (x0, y0) along it, unbounded both ways.
- :class:`Circle`: centre (cx, cy), radius R; ``direction`` +1 counter-clockwise (k_r = 1/R),
  -1 clockwise (k_r = -1/R); s = 0 where the path heads along +x (below the centre for +1,
  above it for -1). Closed, length 2 pi R.
- :class:`Lemniscate`: the lemniscate of **Bernoulli** (figure-eight) with half-width a,
  centred at (cx, cy), its axis along x: in polar form about the centre r^2 = a^2 cos(2 phi),
  parameterized as x = a sin(u) / (1 + cos^2 u), y = -a sin(u) cos(u) / (1 + cos^2 u).
  s = 0 at the centre, heading -45 degrees into the right lobe, which it runs
  counter-clockwise (then the left lobe clockwise); ``direction`` -1 is the mirror image
  about y = cy. Closed, length 2 varpi a = 5.2441 a (varpi = Gamma(1/4)^2 / (2 sqrt(2 pi)),
  the lemniscate constant); |k_r| = 3 r / a^2 with r the distance from the centre, so the
  sharpest turn is 3 / a at the ends of the lobes and the crossing is an inflection point.
- :class:`Spline`: a natural cubic spline through waypoints, with chord-length knots
  (x(t), y(t) each C2, zero curvature at both ends), reparameterized by arc length. Open: its
  length is that of the spline. Beyond the ends the path continues straight along the end
  tangents (k_r = 0), so errors stay defined when the vehicle overshoots; controllers stop
  at the end (:func:`stop_speed`).

Arc length of the parametric curves (lemniscate, spline) is tabulated on a dense grid of the
curve parameter by 5-point Gauss-Legendre quadrature of the speed; s -> parameter is the
table's interpolation refined by Newton steps on the exact integral, so positions, headings
and curvatures are those of the exact curve at s to ~1e-12 m.

Projection is a local search around the previous arc length (the controllers keep it as
state): the path is sampled over ``s_guess +- window`` and the best sample is refined by
Newton's method on d/ds |P - c(s)|^2 = 0. Near the crossing of the figure-eight the other
branch is half a lap away in s, so the projection never jumps to it. Without a previous s
(the first call) the whole path is searched, and a point equally close to two branches
(the crossing) goes to the branch whose direction is closest to the vehicle's heading.
"""

from __future__ import annotations

import bisect
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path as _FilePath

import numpy as np

# Half-width [m] of the local projection search around the previous arc length: far more
# than R moves in a communication step, much less than half a lap of the figure-eight.
SEARCH_WINDOW = 1.0
# Sample spacing [m] of the local search before the Newton refinement.
SEARCH_SPACING = 0.01
# Weight [m] of the heading mismatch in the first (global) projection: ties between two
# branches at the same distance go to the one the vehicle is heading along.
HEADING_WEIGHT = 0.05

# Largest parameter step [m of chord] of the spline's arc-length table (the figure-eight's
# is 5 mm): the Hermite interpolation s -> u is then accurate to ~1e-12 m.
TABLE_SPACING = 0.002
# 5-point Gauss-Legendre nodes and weights on [-1, 1]
_GL_X, _GL_W = np.polynomial.legendre.leggauss(5)

PATH_TYPES = {0: "line", 1: "circle", 2: "figure-eight", 3: "spline"}


@dataclass(frozen=True)
class PathPoint:
    """A point of a path: arc length s [m], position (x, y) [m], direction theta [rad] (not
    wrapped), signed curvature k [1/m] (> 0 turning left)."""

    s: float
    x: float
    y: float
    theta: float
    k: float


def wrap_angle(angle: float) -> float:
    """Wrap to [-pi, pi).

    Args:
        angle: any angle [rad].
    """
    return (angle + math.pi) % (2.0 * math.pi) - math.pi


class Path:
    """Base class: a path parameterized by arc length."""

    #: True for closed paths (s is taken modulo ``length``).
    closed: bool = False
    #: Length [m] (``math.inf`` for the line).
    length: float = math.inf

    # -- to implement -------------------------------------------------------------------
    def _evaluate(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        """(x, y, theta, k) at arc lengths s (an array)."""
        raise NotImplementedError

    # -- public -------------------------------------------------------------------------
    def evaluate(self, s: np.ndarray | Sequence[float]) -> tuple[np.ndarray, ...]:
        """(x [m], y [m], theta [rad], k [1/m]) at an array of arc lengths s [m].

        Args:
            s: arc lengths [m]; closed paths repeat, open paths continue straight beyond
                their ends.
        """
        return self._evaluate(np.asarray(s, dtype=float))

    def point(self, s: float) -> PathPoint:
        """The path point at arc length s [m] (the ``s`` of the result is the argument).

        Args:
            s: arc length [m].
        """
        x, y, theta, k = self._evaluate(np.array([float(s)]))
        return PathPoint(float(s), float(x[0]), float(y[0]), float(theta[0]), float(k[0]))

    def sample(self, n: int = 400, margin: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """n points (x, y) along the path for plotting (the line: +-``margin`` m around s = 0).

        Args:
            n: number of points.
            margin: for the line only, the extent drawn on each side of its origin [m].
        """
        end = self.length if math.isfinite(self.length) else margin
        start = 0.0 if math.isfinite(self.length) else -margin
        x, y, _, _ = self._evaluate(np.linspace(start, end, n))
        return x, y

    def project(
        self,
        x: float,
        y: float,
        s_guess: float | None = None,
        heading: float | None = None,
        window: float = SEARCH_WINDOW,
    ) -> PathPoint:
        """The path point nearest to (x, y) [m].

        Args:
            x: x of the point to project [m].
            y: y of the point [m].
            s_guess: the previous projection's arc length [m]: only s_guess +- window is
                searched, and on closed paths the result is the s nearest to it (s is not
                wrapped, it counts on over laps). None: the whole path (one lap, or the
                stretch from 0 to the length for open paths, extended by ``window``).
            heading: the vehicle's heading [rad]; with ``s_guess`` None it breaks ties
                between branches at the same distance (the crossing of the figure-eight).
            window: half-width of the local search [m].
        """
        if s_guess is not None:
            # local search: Newton from the previous arc length finds the nearest local
            # minimum of the distance; sampling the window only if that fails
            lo, hi = s_guess - window, s_guess + window
            s = self._refine(x, y, s_guess, lo, hi)
            if s is not None:
                return self.point(s)
        elif math.isfinite(self.length):
            lo, hi = (0.0, self.length) if self.closed else (-window, self.length + window)
        else:
            lo, hi = -window, window  # (the line overrides project())
        n = max(int(math.ceil((hi - lo) / SEARCH_SPACING)), 8) + 1
        samples = np.linspace(lo, hi, n)
        px, py, pth, _ = self._evaluate(samples)
        cost = (px - x) ** 2 + (py - y) ** 2
        if s_guess is None and heading is not None:
            mismatch = 1.0 - np.cos(pth - heading)  # 0 when heading along the path
            cost = cost + (HEADING_WEIGHT * mismatch) ** 2
        best = float(samples[int(np.argmin(cost))])
        s = self._refine(x, y, best, lo, hi)
        return self.point(best if s is None else s)

    def _refine(self, x: float, y: float, s: float, lo: float, hi: float) -> float | None:
        """Newton on f(s) = (P - c(s)) . t(s) = 0, the foot of the normal from P, in (lo, hi).

        f'(s) = -(1 - k (P - c) . n): a minimum of the distance needs 1 - k (P - c) . n > 0
        (P on the near side of the centre of curvature). Returns None if the iteration
        leaves the interval, meets a maximum or does not converge.
        """
        for _ in range(12):
            p = self.point(s)
            dx, dy = x - p.x, y - p.y
            c, sn = math.cos(p.theta), math.sin(p.theta)
            along = dx * c + dy * sn
            slope = 1.0 - p.k * (-dx * sn + dy * c)
            if slope <= 1e-6:
                return None
            step = along / slope
            s += step
            if not lo < s < hi:
                return None
            if abs(step) < 1e-11:
                return s
        return None


class Line(Path):
    """The straight line through (x0, y0) with heading ``heading`` (the paper's path).

    Args:
        x0: x of its origin point, s = 0 [m].
        y0: y of its origin point [m].
        heading: direction of travel theta_r [rad].
    """

    closed = False
    length = math.inf

    def __init__(self, x0: float = 0.0, y0: float = 0.0, heading: float = 0.0):
        self.x0, self.y0, self.heading = float(x0), float(y0), float(heading)
        self._c, self._s = math.cos(self.heading), math.sin(self.heading)

    def _evaluate(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        return (
            self.x0 + s * self._c,
            self.y0 + s * self._s,
            np.full_like(s, self.heading),
            np.zeros_like(s),
        )

    def project(
        self,
        x: float,
        y: float,
        s_guess: float | None = None,
        heading: float | None = None,
        window: float = SEARCH_WINDOW,
    ) -> PathPoint:
        """Closed form: s = (P - P0) . t (the arguments other than x, y do not matter).

        Args:
            x: x of the point [m].
            y: y of the point [m].
            s_guess: unused.
            heading: unused.
            window: unused.
        """
        s = self._c * (x - self.x0) + self._s * (y - self.y0)
        return self.point(s)


class Circle(Path):
    """Circle of centre (cx, cy) and radius R, travelled counter- or clockwise.

    s = 0 where the path heads along +x: at (cx, cy - R) for +1, (cx, cy + R) for -1.

    Args:
        cx: x of the centre [m].
        cy: y of the centre [m].
        radius: R [m], > 0.
        direction: +1 counter-clockwise (k_r = 1/R), -1 clockwise (k_r = -1/R).
    """

    closed = True

    def __init__(self, cx: float, cy: float, radius: float, direction: int = 1):
        if not radius > 0.0:
            raise ValueError(f"radius = {radius!r}: must be > 0")
        if direction not in (1, -1):
            raise ValueError(f"direction = {direction!r}: must be 1 or -1")
        self.cx, self.cy, self.radius, self.direction = (
            float(cx),
            float(cy),
            float(radius),
            direction,
        )
        self.length = 2.0 * math.pi * self.radius
        self._phi0 = -direction * math.pi / 2.0  # polar angle of s = 0 about the centre

    def _evaluate(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        phi = self._phi0 + self.direction * s / self.radius
        return (
            self.cx + self.radius * np.cos(phi),
            self.cy + self.radius * np.sin(phi),
            phi + self.direction * math.pi / 2.0,
            np.full_like(s, self.direction / self.radius),
        )

    def project(
        self,
        x: float,
        y: float,
        s_guess: float | None = None,
        heading: float | None = None,
        window: float = SEARCH_WINDOW,
    ) -> PathPoint:
        """Closed form: the polar angle of (x, y) about the centre; s is unwrapped to lie
        nearest to ``s_guess`` (in [0, 2 pi R) without one).

        Args:
            x: x of the point [m].
            y: y of the point [m].
            s_guess: previous arc length [m] or None.
            heading: unused (the circle has one branch).
            window: unused.
        """
        phi = math.atan2(y - self.cy, x - self.cx)
        s = self.direction * (phi - self._phi0) * self.radius
        ref = s_guess if s_guess is not None else 0.5 * self.length
        s += self.length * round((ref - s) / self.length)
        if s_guess is None:
            s %= self.length
        return self.point(s)


class _ParametricPath(Path):
    """A curve c(u), u in [u0, u1], given with its first two derivatives, by arc length.

    Subclasses provide ``_curve(u) -> (x, y, x', y', x'', y'')`` (vectorized) and call
    :meth:`_tabulate`.
    """

    def _curve(self, u: np.ndarray) -> tuple[np.ndarray, ...]:
        raise NotImplementedError

    def _speed(self, u: np.ndarray) -> np.ndarray:
        _, _, dx, dy, _, _ = self._curve(u)
        return np.hypot(dx, dy)

    def _integral(self, a: np.ndarray, b: np.ndarray) -> np.ndarray:
        """Arc length from a to b (arrays), 5-point Gauss-Legendre."""
        mid, half = 0.5 * (a + b), 0.5 * (b - a)
        nodes = mid[..., None] + half[..., None] * _GL_X
        return half * (self._speed(nodes) @ _GL_W)

    def _tabulate(self, grid: np.ndarray) -> None:
        """Cumulative arc length on a grid of the curve parameter (increasing)."""
        self._u = np.asarray(grid, dtype=float)
        u0, u1 = float(self._u[0]), float(self._u[-1])
        pieces = self._integral(self._u[:-1], self._u[1:])
        self._s = np.concatenate(([0.0], np.cumsum(pieces)))
        self.length = float(self._s[-1])
        self._duds = 1.0 / self._speed(self._u)
        self._s_list, self._u_list = self._s.tolist(), self._u.tolist()
        self._duds_list = self._duds.tolist()
        _, _, dx, dy, _, _ = self._curve(np.array([u0, u1]))
        self._end_theta = (math.atan2(dy[0], dx[0]), math.atan2(dy[1], dx[1]))

    def parameter(self, s: np.ndarray) -> np.ndarray:
        """Curve parameter u at arc lengths s in [0, length].

        Cubic Hermite interpolation of the table (u_j, s_j) with the exact slopes
        du/ds = 1 / |c'(u_j)|: with the table's spacing (a few mm) its error is below
        1e-10 m in s (unit speed to 1e-8), and every point it gives lies exactly on the curve.

        Args:
            s: arc lengths [m], within [0, length].
        """
        j = np.clip(np.searchsorted(self._s, s, side="right") - 1, 0, len(self._u) - 2)
        s0, s1 = self._s[j], self._s[j + 1]
        h = s1 - s0
        t = (s - s0) / h
        t2, t3 = t * t, t * t * t
        return (
            (2 * t3 - 3 * t2 + 1) * self._u[j]
            + (t3 - 2 * t2 + t) * h * self._duds[j]
            + (-2 * t3 + 3 * t2) * self._u[j + 1]
            + (t3 - t2) * h * self._duds[j + 1]
        )

    def _on_curve(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        x, y, dx, dy, ddx, ddy = self._curve(self.parameter(s))
        speed2 = dx * dx + dy * dy
        return x, y, np.arctan2(dy, dx), (dx * ddy - dy * ddx) / speed2**1.5

    # Scalar versions of the above in plain floats: the projection's Newton steps evaluate
    # one point at a time, where NumPy's per-call overhead would dominate.
    def _curve1(self, u: float) -> tuple[float, float, float, float, float, float]:
        raise NotImplementedError

    def _on_curve1(self, s: float) -> tuple[float, float, float, float]:
        table = self._s_list
        j = min(max(bisect.bisect_right(table, s) - 1, 0), len(table) - 2)
        s0, h = table[j], table[j + 1] - table[j]
        t = (s - s0) / h
        t2, t3 = t * t, t * t * t
        u = (
            (2 * t3 - 3 * t2 + 1) * self._u_list[j]
            + (t3 - 2 * t2 + t) * h * self._duds_list[j]
            + (-2 * t3 + 3 * t2) * self._u_list[j + 1]
            + (t3 - t2) * h * self._duds_list[j + 1]
        )
        x, y, dx, dy, ddx, ddy = self._curve1(u)
        speed2 = dx * dx + dy * dy
        return x, y, math.atan2(dy, dx), (dx * ddy - dy * ddx) / speed2**1.5


class Lemniscate(_ParametricPath):
    """Lemniscate of Bernoulli (figure-eight) of half-width a [m] centred at (cx, cy) [m].

    x = cx + a sin(u) / (1 + cos^2 u), y = cy - direction a sin(u) cos(u) / (1 + cos^2 u),
    u in [0, 2 pi); s = 0 at the centre.

    Args:
        a: half-width [m] (centre to the end of a lobe), > 0.
        cx: x of the centre (the crossing) [m].
        cy: y of the centre [m].
        direction: +1: the right lobe counter-clockwise (heading -45 degrees at s = 0);
            -1: the mirror image about y = cy.
    """

    closed = True

    def __init__(self, a: float, cx: float = 0.0, cy: float = 0.0, direction: int = 1):
        if not a > 0.0:
            raise ValueError(f"lemniscate_a = {a!r}: must be > 0")
        if direction not in (1, -1):
            raise ValueError(f"direction = {direction!r}: must be 1 or -1")
        self.a, self.cx, self.cy, self.direction = float(a), float(cx), float(cy), direction
        self._tabulate(np.linspace(0.0, 2.0 * math.pi, 2049))

    def _curve(self, u: np.ndarray) -> tuple[np.ndarray, ...]:
        a, m = self.a, -self.direction
        su, cu = np.sin(u), np.cos(u)
        d = 1.0 + cu * cu
        dd = -2.0 * su * cu  # d'
        ddd = -2.0 * (cu * cu - su * su)  # d''
        # x = a su / d, y = m a su cu / d = m a sin(2u) / (2 d)
        f, df, ddf = su, cu, -su
        g, dg, ddg = 0.5 * np.sin(2 * u), np.cos(2 * u), -2.0 * np.sin(2 * u)
        x = f / d
        dx = (df * d - f * dd) / d**2
        ddx = (ddf * d - f * ddd) / d**2 - 2.0 * dd * (df * d - f * dd) / d**3
        y = g / d
        dy = (dg * d - g * dd) / d**2
        ddy = (ddg * d - g * ddd) / d**2 - 2.0 * dd * (dg * d - g * dd) / d**3
        return self.cx + a * x, self.cy + m * a * y, a * dx, m * a * dy, a * ddx, m * a * ddy

    def _curve1(self, u: float) -> tuple[float, float, float, float, float, float]:
        a, m = self.a, -self.direction
        su, cu = math.sin(u), math.cos(u)
        s2, c2 = math.sin(2.0 * u), math.cos(2.0 * u)
        d, dd, ddd = 1.0 + cu * cu, -2.0 * su * cu, -2.0 * c2
        f, df, ddf = su, cu, -su
        g, dg, ddg = 0.5 * s2, c2, -2.0 * s2
        x = f / d
        dx = (df * d - f * dd) / d**2
        ddx = (ddf * d - f * ddd) / d**2 - 2.0 * dd * (df * d - f * dd) / d**3
        y = g / d
        dy = (dg * d - g * dd) / d**2
        ddy = (ddg * d - g * ddd) / d**2 - 2.0 * dd * (dg * d - g * dd) / d**3
        return self.cx + a * x, self.cy + m * a * y, a * dx, m * a * dy, a * ddx, m * a * ddy

    def _evaluate(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        return self._on_curve(np.mod(s, self.length))

    def point(self, s: float) -> PathPoint:
        """The path point at arc length s [m] (taken modulo the length).

        Args:
            s: arc length [m].
        """
        x, y, theta, k = self._on_curve1(float(s) % self.length)
        return PathPoint(float(s), x, y, theta, k)


class Spline(_ParametricPath):
    """Natural cubic spline through waypoints (chord-length knots), by arc length; open.

    Args:
        waypoints: (x, y) pairs [m], at least two, no two consecutive ones equal.
    """

    closed = False

    def __init__(self, waypoints: Sequence[tuple[float, float]]):
        pts = np.asarray(waypoints, dtype=float)
        if pts.ndim != 2 or pts.shape[1] != 2 or len(pts) < 2:
            raise ValueError("waypoints: need at least two (x, y) points")
        if not np.all(np.isfinite(pts)):
            raise ValueError("waypoints: all coordinates must be finite")
        chords = np.hypot(*np.diff(pts, axis=0).T)
        if np.any(chords < 1e-9):
            i = int(np.argmin(chords))
            raise ValueError(f"waypoints {i + 1} and {i + 2} coincide")
        self.waypoints = pts
        self.knots = np.concatenate(([0.0], np.cumsum(chords)))
        self._mx = _natural_second_derivatives(self.knots, pts[:, 0])
        self._my = _natural_second_derivatives(self.knots, pts[:, 1])
        self._knots_list, self._mx_list, self._my_list = (
            self.knots.tolist(),
            self._mx.tolist(),
            self._my.tolist(),
        )
        self._px, self._py = pts[:, 0].tolist(), pts[:, 1].tolist()
        # table intervals of at most TABLE_SPACING, at least 64 per segment; the knots are
        # table nodes
        counts = [max(64, math.ceil(c / TABLE_SPACING)) for c in chords]
        grid = [
            np.linspace(a, b, n, endpoint=False)
            for a, b, n in zip(self.knots[:-1], self.knots[1:], counts, strict=True)
        ]
        self._tabulate(np.concatenate([*grid, self.knots[-1:]]))
        #: arc length [m] at each waypoint
        self.knot_s = self._s[np.concatenate(([0], np.cumsum(counts)))].copy()
        sx, sy, _, _ = self._on_curve(np.array([0.0, self.length]))
        self._ends = ((float(sx[0]), float(sy[0])), (float(sx[1]), float(sy[1])))

    def _curve(self, u: np.ndarray) -> tuple[np.ndarray, ...]:
        t = self.knots
        j = np.clip(np.searchsorted(t, u, side="right") - 1, 0, len(t) - 2)
        h = t[j + 1] - t[j]
        a = (t[j + 1] - u) / h  # weight of the left knot
        b = 1.0 - a
        out = []
        for p, m in ((self.waypoints[:, 0], self._mx), (self.waypoints[:, 1], self._my)):
            p0, p1, m0, m1 = p[j], p[j + 1], m[j], m[j + 1]
            value = a * p0 + b * p1 + ((a**3 - a) * m0 + (b**3 - b) * m1) * h * h / 6.0
            slope = (p1 - p0) / h + (-(3 * a * a - 1) * m0 + (3 * b * b - 1) * m1) * h / 6.0
            curv = a * m0 + b * m1
            out.append((value, slope, curv))
        (x, dx, ddx), (y, dy, ddy) = out
        return x, y, dx, dy, ddx, ddy

    def _curve1(self, u: float) -> tuple[float, float, float, float, float, float]:
        t = self._knots_list
        j = min(max(bisect.bisect_right(t, u) - 1, 0), len(t) - 2)
        h = t[j + 1] - t[j]
        a = (t[j + 1] - u) / h
        b = 1.0 - a
        out = []
        for p, m in ((self._px, self._mx_list), (self._py, self._my_list)):
            p0, p1, m0, m1 = p[j], p[j + 1], m[j], m[j + 1]
            out.append(a * p0 + b * p1 + ((a**3 - a) * m0 + (b**3 - b) * m1) * h * h / 6.0)
            out.append((p1 - p0) / h + (-(3 * a * a - 1) * m0 + (3 * b * b - 1) * m1) * h / 6.0)
            out.append(a * m0 + b * m1)
        x, dx, ddx, y, dy, ddy = out
        return x, y, dx, dy, ddx, ddy

    def point(self, s: float) -> PathPoint:
        """The path point at arc length s [m]; straight on beyond the ends.

        Args:
            s: arc length [m].
        """
        s = float(s)
        if s < 0.0 or s > self.length:
            (ex, ey), th = (
                (self._ends[0], self._end_theta[0])
                if s < 0
                else (
                    self._ends[1],
                    self._end_theta[1],
                )
            )
            over = s if s < 0 else s - self.length
            return PathPoint(s, ex + over * math.cos(th), ey + over * math.sin(th), th, 0.0)
        return PathPoint(s, *self._on_curve1(s))

    def _evaluate(self, s: np.ndarray) -> tuple[np.ndarray, ...]:
        inside = np.clip(s, 0.0, self.length)
        x, y, theta, k = self._on_curve(inside)
        # straight extensions beyond the ends, along the end tangents
        before, after = s < 0.0, s > self.length
        if np.any(before) or np.any(after):
            x, y, theta, k = (np.array(v, dtype=float) for v in (x, y, theta, k))
            over = np.where(before, s, np.where(after, s - self.length, 0.0))
            th = np.where(before, self._end_theta[0], self._end_theta[1])
            ext = before | after
            x = np.where(ext, x + over * np.cos(th), x)
            y = np.where(ext, y + over * np.sin(th), y)
            theta = np.where(ext, th, theta)
            k = np.where(ext, 0.0, k)
        return x, y, theta, k


def _natural_second_derivatives(t: np.ndarray, p: np.ndarray) -> np.ndarray:
    """Second derivatives at the knots of the natural cubic spline through (t_i, p_i)."""
    n = len(t)
    m = np.zeros(n)
    if n < 3:
        return m  # two points: a straight segment
    h = np.diff(t)
    a = np.zeros((n - 2, n - 2))
    rhs = 6.0 * ((p[2:] - p[1:-1]) / h[1:] - (p[1:-1] - p[:-2]) / h[:-1])
    for i in range(n - 2):
        a[i, i] = 2.0 * (h[i] + h[i + 1])
        if i > 0:
            a[i, i - 1] = h[i]
        if i < n - 3:
            a[i, i + 1] = h[i + 1]
    m[1:-1] = np.linalg.solve(a, rhs)
    return m


def parse_waypoints(text: str) -> list[tuple[float, float]]:
    """Waypoints from text: "x1 y1; x2 y2; ..." or one "x, y" / "x y" pair per line [m].

    Lines starting with '#' and a header line without numbers are skipped.

    Args:
        text: the waypoints, inline or the contents of a waypoint file.

    Raises:
        ValueError: a pair that is not two numbers (named by its position).
    """
    points = []
    first = True
    for item in (item for line in text.splitlines() for item in line.split(";")):
        item = item.split("#", 1)[0].strip()
        if not item:
            continue
        fields = item.replace(",", " ").split()
        try:
            values = [float(f) for f in fields]
        except ValueError:
            if first:
                first = False
                continue  # a header line such as "x,y"
            raise ValueError(f"waypoint {item!r}: expected two numbers 'x y'") from None
        first = False
        if len(values) != 2:
            raise ValueError(f"waypoint {item!r}: expected two numbers 'x y'")
        points.append((values[0], values[1]))
    return points


def read_waypoints(path: str | _FilePath) -> list[tuple[float, float]]:
    """Waypoints from a file (CSV "x,y" per line, optional header, '#' comments) [m].

    Args:
        path: the file.
    """
    try:
        text = _FilePath(path).read_text(encoding="utf-8")
    except OSError as err:
        raise ValueError(f"waypoints_file {str(path)!r}: cannot read it ({err.strerror})") from None
    return parse_waypoints(text)


def make_path(
    path_type: int,
    *,
    line_x: float = 0.0,
    line_y: float = 0.0,
    line_heading: float = 0.0,
    center_x: float = 0.0,
    center_y: float = 1.0,
    radius: float = 1.0,
    direction: int = 1,
    lemniscate_a: float = 2.0,
    waypoints: str = "",
    waypoints_file: str = "",
) -> Path:
    """The path a controller's parameters describe (the same names as the FMU parameters).

    Args:
        path_type: 0 line, 1 circle, 2 figure-eight (lemniscate of Bernoulli), 3 spline.
        line_x: line: x of its origin point [m].
        line_y: line: y of its origin point [m].
        line_heading: line: its heading [rad].
        center_x: circle, figure-eight: x of the centre [m].
        center_y: circle, figure-eight: y of the centre [m].
        radius: circle: radius [m].
        direction: circle, figure-eight: +1 or -1 (see the classes).
        lemniscate_a: figure-eight: half-width a [m].
        waypoints: spline: inline "x1 y1; x2 y2; ..." [m] (used if not empty).
        waypoints_file: spline: a file of "x,y" lines [m] (used if ``waypoints`` is empty).

    Raises:
        ValueError: an unknown path type or a bad parameter (the message names it).
    """
    if path_type == 0:
        return Line(line_x, line_y, line_heading)
    if path_type == 1:
        return Circle(center_x, center_y, radius, int(direction))
    if path_type == 2:
        return Lemniscate(lemniscate_a, center_x, center_y, int(direction))
    if path_type == 3:
        if waypoints.strip():
            points = parse_waypoints(waypoints)
        elif waypoints_file.strip():
            points = read_waypoints(waypoints_file.strip())
        else:
            raise ValueError("path_type 3 (spline) needs waypoints or waypoints_file")
        return Spline(points)
    raise ValueError(f"path_type = {path_type!r}: expected one of {sorted(PATH_TYPES)}")


def stop_speed(path: Path, s: float, v_cruise: float, deceleration: float) -> float:
    """Speed command [m/s]: v_cruise, braking at ``deceleration`` to stop at an open path's end.

    v_ref = min(v_cruise, sqrt(2 deceleration (L - s))), and 0 once s >= L: a constant
    deceleration that reaches 0 at the end. Closed paths and the line: always v_cruise.

    Args:
        path: the path.
        s: arc length of the guide point's projection [m].
        v_cruise: cruise speed [m/s].
        deceleration: braking deceleration [m/s^2], > 0.
    """
    if path.closed or not math.isfinite(path.length):
        return v_cruise
    remaining = path.length - s
    if remaining <= 0.0:
        return 0.0
    return min(v_cruise, math.sqrt(2.0 * deceleration * remaining))


def lateral_error(point: PathPoint, x: float, y: float) -> float:
    """Signed distance [m] of (x, y) from the path at ``point``, positive left of it (eq. (4)).

    Args:
        point: the projection of (x, y) on the path.
        x: x of the point [m].
        y: y of the point [m].
    """
    return -math.sin(point.theta) * (x - point.x) + math.cos(point.theta) * (y - point.y)
