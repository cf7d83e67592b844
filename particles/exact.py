"""Exact solutions of the SPH validation cases (particles validate CASE), derived here.

Taylor-Green vortex (2D, periodic box of side L, k = 2 pi / L): the velocity
    u = -U e^{bt} cos(kx) sin(ky),  v = U e^{bt} sin(kx) cos(ky),  b = -2 nu k^2
is divergence free and its convective term is a gradient, so it solves the Navier-Stokes
equations with p = -rho U^2 / 4 (cos 2kx + cos 2ky) e^{2bt}. The largest speed decays as
e^{bt}, the kinetic energy as e^{2bt}. (L = 1: b = -8 pi^2 nu, nu = U L / Re.)

Poiseuille flow (plates y = 0 and y = L, body force F along x, at rest at t = 0): the
steady profile u_s = F y (L - y) / (2 nu) and, by separation of variables of
u_t = nu u_yy + F with u = 0 at both plates, the transient
    u = u_s - sum_{n odd} 4 F L^2 / (nu pi^3 n^3) sin(n pi y / L) e^{-n^2 pi^2 nu t / L^2}
(the sine series of u_s has coefficients 8 L^2 / (pi^3 n^3) F / (2 nu) for odd n).

Couette flow (the plate y = L moving at U from t = 0, y = 0 at rest): u_s = U y / L and
    u = U y / L + sum_{n >= 1} 2 U (-1)^n / (n pi) sin(n pi y / L) e^{-n^2 pi^2 nu t / L^2}
(the sine series of -U y / L on (0, L)). Both as Morris, Fox & Zhu (1997).

Monaghan's elliptical drop (inviscid, free surface, no gravity): a linear velocity field
u = -A x, v = A y keeps a drop of area pi R^2 an ellipse with semi-axes a (x) and
b = R^2 / a (y); with the pressure p0 (1 - x^2 / a^2 - y^2 / b^2) the x and y momentum
equations give -A' + A^2 = 2 p0 / (rho a^2) and A' + A^2 = 2 p0 / (rho b^2), whose p0
eliminated is
    dA/dt = A^2 (a^4 - R^4) / (a^4 + R^4),   da/dt = -a A,
integrated here by classical Runge-Kutta (RK4) from A(0) = A0, a(0) = R, and p0 =
rho a^2 (A^2 - A') / 2 (at t = 0: rho A0^2 R^2 / 2).
"""
from __future__ import annotations

import math

import numpy as np


# -- Taylor-Green ------------------------------------------------------------------------
def taylor_green_rate(nu: float, length: float = 1.0) -> float:
    """b = -2 nu k^2, k = 2 pi / L: the velocity's decay rate (1/s), negative."""
    k = 2.0 * math.pi / length
    return -2.0 * nu * k * k


def taylor_green_velocity(x, y, t: float, speed: float, nu: float, length: float = 1.0):
    """(u, v) of the vortex at points (x, y) at time t."""
    k = 2.0 * math.pi / length
    f = speed * math.exp(taylor_green_rate(nu, length) * t)
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    return -f * np.cos(k * x) * np.sin(k * y), f * np.sin(k * x) * np.cos(k * y)


def taylor_green_pressure(x, y, t: float, speed: float, nu: float, rho: float,
                          length: float = 1.0):
    """p = -rho U^2 / 4 (cos 2kx + cos 2ky) e^{2bt} (zero mean)."""
    k = 2.0 * math.pi / length
    f = math.exp(2.0 * taylor_green_rate(nu, length) * t)
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    return -0.25 * rho * speed ** 2 * (np.cos(2 * k * x) + np.cos(2 * k * y)) * f


# -- Poiseuille and Couette ----------------------------------------------------------------
def _modes(t: float, nu: float, width: float, odd: bool, terms: int):
    n = np.arange(1, 2 * terms, 2, dtype=np.float64) if odd else \
        np.arange(1, terms + 1, dtype=np.float64)
    return n, np.exp(-(n * math.pi) ** 2 * nu * t / width ** 2)


def poiseuille_velocity(y, t: float, force: float, nu: float, width: float,
                        terms: int = 200):
    """u(y, t) between plates y = 0 and y = width driven by ``force`` (m/s^2) from rest."""
    y = np.asarray(y, np.float64)
    steady = force * y * (width - y) / (2.0 * nu)
    if math.isinf(t):
        return steady
    n, decay = _modes(t, nu, width, True, terms)
    coef = 4.0 * force * width ** 2 / (nu * math.pi ** 3 * n ** 3) * decay
    return steady - np.sin(np.multiply.outer(y, n) * math.pi / width) @ coef


def couette_velocity(y, t: float, speed: float, nu: float, width: float, terms: int = 2000):
    """u(y, t) between a plate at rest (y = 0) and one moving at ``speed`` (y = width) from
    t = 0, the fluid at rest before."""
    y = np.asarray(y, np.float64)
    steady = speed * y / width
    if math.isinf(t):
        return steady
    n, decay = _modes(t, nu, width, False, terms)
    coef = 2.0 * speed * (-1.0) ** n / (n * math.pi) * decay
    return steady + np.sin(np.multiply.outer(y, n) * math.pi / width) @ coef


def channel_steady_time(nu: float, width: float, fraction: float = 1e-3) -> float:
    """The time after which the slowest mode, e^{-pi^2 nu t / L^2}, is below ``fraction``."""
    return -math.log(fraction) * width ** 2 / (math.pi ** 2 * nu)


# -- the elliptical drop ---------------------------------------------------------------------
def elliptical_drop(t: float, rate: float, radius: float = 1.0, steps: int | None = None):
    """(a, b, A) at time t: the semi-axes along x (shrinking) and y, and the strain rate A,
    from the ODE above by RK4 (``steps`` of it; default 2000 per unit of A0 t, at least 200)."""
    r4 = radius ** 4

    def f(big_a, a):
        a4 = a ** 4
        return big_a * big_a * (a4 - r4) / (a4 + r4), -a * big_a

    if t < 0:
        raise ValueError(f"t must be >= 0, got {t}")
    n = steps or max(200, int(2000 * abs(rate) * t))
    h = t / n
    big_a, a = float(rate), float(radius)
    for _ in range(n):  # plain floats: the loop is short and numpy's overhead would dominate
        k1 = f(big_a, a)
        k2 = f(big_a + 0.5 * h * k1[0], a + 0.5 * h * k1[1])
        k3 = f(big_a + 0.5 * h * k2[0], a + 0.5 * h * k2[1])
        k4 = f(big_a + h * k3[0], a + h * k3[1])
        big_a += h / 6.0 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0])
        a += h / 6.0 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1])
    return a, radius ** 2 / a, big_a


def elliptical_drop_pressure(x, y, rate: float, rho: float, radius: float = 1.0):
    """The initial pressure of the circular drop: rho A0^2 / 2 (R^2 - x^2 - y^2)."""
    x, y = np.asarray(x, np.float64), np.asarray(y, np.float64)
    return 0.5 * rho * rate ** 2 * (radius ** 2 - x * x - y * y)


# -- errors and orders -----------------------------------------------------------------------
def l2_relative(numeric, exact) -> float:
    """sqrt(sum |numeric - exact|^2 / sum |exact|^2) over the points (rows of vectors)."""
    numeric, exact = np.asarray(numeric, np.float64), np.asarray(exact, np.float64)
    den = float(np.sum(exact * exact))
    return float(math.sqrt(np.sum((numeric - exact) ** 2) / den)) if den > 0 else math.inf


def observed_orders(resolutions, errors) -> list:
    """log(e_k / e_{k+1}) / log(R_{k+1} / R_k) between successive resolutions (None where
    an error is 0 or not finite)."""
    out = []
    for (r0, e0), (r1, e1) in zip(zip(resolutions, errors), zip(resolutions[1:], errors[1:])):
        ok = all(math.isfinite(v) and v > 0 for v in (e0, e1)) and r1 != r0
        out.append(math.log(e0 / e1) / math.log(r1 / r0) if ok else None)
    return out
