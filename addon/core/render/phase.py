"""Phase functions, each normalised over the sphere (2 pi * integral over cos(theta) in [-1, 1] = 1).

The paper's own cloud phase function is not here.  The paper uses "an analytic approximation proposed by
Kokhanovsky" (Optical properties of terrestrial clouds, Earth-Science Reviews 64, 2004), normalised, and gives
neither its formula nor its coefficients; we could not obtain the form from any reachable source or public code,
and inventing coefficients would pass an unknown function off as the paper's.  What replaces it serves the same
purpose (an analytic cloud-droplet phase function, no tabulation tool needed): the fit below, whose error against
exact Lorenz-Mie is measured and published (README, "Cloud phase function").

The cloud default is the analytic Mie approximation of Jendersie and d'Eon (SIGGRAPH 2023 Talks, "An Approximate
Mie Scattering Function for Fog and Cloud Rendering"): a blend of Henyey-Greenstein and Draine lobes whose
parameters are fitted functions of the droplet diameter d (5-50 um).  Henyey-Greenstein, a two-lobe HG and
Cornette-Shanks are options; a table of the exact Lorenz-Mie phase function of a cloud droplet size distribution,
computed with miepython, is the accuracy reference.
"""
from __future__ import annotations

import hashlib
import math

import numpy as np
from numba import njit

from .. import cache_root
from ..sky import PHASE_FUNCTIONS

INV_4PI = 1.0 / (4.0 * math.pi)

# Kinds, as the kernels know them.
ISOTROPIC, HENYEY_GREENSTEIN, TWO_LOBE_HG, CORNETTE_SHANKS, JENDERSIE_DEON, TABULATED, RAYLEIGH = range(7)
KIND_NAMES = dict(zip(PHASE_FUNCTIONS, (ISOTROPIC, HENYEY_GREENSTEIN, TWO_LOBE_HG, CORNETTE_SHANKS, JENDERSIE_DEON,
                                        TABULATED, RAYLEIGH)))


@njit(cache=True)
def henyey_greenstein(cos_theta: float, g: float) -> float:
    denom = 1.0 + g * g - 2.0 * g * cos_theta
    return (1.0 - g * g) * INV_4PI / (denom * math.sqrt(denom))


@njit(cache=True)
def cornette_shanks(cos_theta: float, g: float) -> float:
    denom = 1.0 + g * g - 2.0 * g * cos_theta
    return (3.0 * (1.0 - g * g) * (1.0 + cos_theta * cos_theta)
            / (8.0 * math.pi * (2.0 + g * g) * denom * math.sqrt(denom)))


@njit(cache=True)
def draine(cos_theta: float, g: float, alpha: float) -> float:
    denom = 1.0 + g * g - 2.0 * g * cos_theta
    return ((1.0 - g * g) * (1.0 + alpha * cos_theta * cos_theta)
            / (4.0 * math.pi * (1.0 + alpha * (1.0 + 2.0 * g * g) / 3.0) * denom * math.sqrt(denom)))


@njit(cache=True)
def rayleigh(cos_theta: float) -> float:
    return 3.0 / (16.0 * math.pi) * (1.0 + cos_theta * cos_theta)


def jendersie_deon_parameters(diameter_um: float) -> tuple[float, float, float, float]:
    """(g_HG, g_D, alpha, w_D) of the fit, for a droplet diameter in micrometres (valid 5 to 50)."""
    d = float(diameter_um)
    if not 5.0 <= d <= 50.0:
        raise ValueError(f"droplet diameter must be from 5 to 50 um for the Jendersie-d'Eon fit, got {d:g}")
    g_hg = math.exp(-0.0990567 / (d - 1.67154))
    g_d = math.exp(-2.20679 / (d + 3.91029) - 0.428934)
    alpha = math.exp(3.62489 - 8.29288 / (d + 5.52825))
    w_d = math.exp(-0.599085 / (d - 0.641583) - 0.665888)
    return g_hg, g_d, alpha, w_d


@njit(cache=True)
def _tabulated(cos_theta: float, cos_table: np.ndarray, values: np.ndarray) -> float:
    # cos_table ascending; linear interpolation in cos(theta).
    n = cos_table.shape[0]
    if cos_theta <= cos_table[0]:
        return values[0]
    if cos_theta >= cos_table[n - 1]:
        return values[n - 1]
    lo, hi = 0, n - 1
    while hi - lo > 1:
        mid = (lo + hi) // 2
        if cos_table[mid] <= cos_theta:
            lo = mid
        else:
            hi = mid
    t = (cos_theta - cos_table[lo]) / (cos_table[hi] - cos_table[lo])
    return values[lo] * (1.0 - t) + values[hi] * t


@njit(cache=True)
def evaluate(kind: int, prm: np.ndarray, cos_table: np.ndarray, values: np.ndarray, cos_theta: float) -> float:
    """Phase function value (1/sr) at cos(theta) = cos_theta."""
    if kind == HENYEY_GREENSTEIN:
        return henyey_greenstein(cos_theta, prm[0])
    if kind == TWO_LOBE_HG:
        return prm[2] * henyey_greenstein(cos_theta, prm[0]) + (1.0 - prm[2]) * henyey_greenstein(cos_theta, prm[1])
    if kind == CORNETTE_SHANKS:
        return cornette_shanks(cos_theta, prm[0])
    if kind == JENDERSIE_DEON:
        return (1.0 - prm[3]) * henyey_greenstein(cos_theta, prm[0]) + prm[3] * draine(cos_theta, prm[1], prm[2])
    if kind == TABULATED:
        return _tabulated(cos_theta, cos_table, values)
    if kind == RAYLEIGH:
        return rayleigh(cos_theta)
    return INV_4PI


class Phase:
    """A phase function as the kernels take it: kind, 4 parameters, and a table (for 'mie')."""

    def __init__(self, name: str = "jendersie_deon", g: float = 0.85, g2: float = -0.3, weight: float = 0.9,
                 diameter_um: float = 20.0, table: tuple[np.ndarray, np.ndarray] | None = None) -> None:
        if name not in KIND_NAMES:
            raise ValueError(f"phase function must be one of {', '.join(KIND_NAMES)}, got {name!r}")
        if name in ("henyey_greenstein", "two_lobe_hg", "cornette_shanks") and not -1.0 < g < 1.0:
            raise ValueError(f"g must lie strictly between -1 and 1, got {g}")
        self.name, self.kind = name, KIND_NAMES[name]
        self.params = np.zeros(4)
        self.cos_table = np.zeros(2)
        self.values = np.zeros(2)
        if name in ("henyey_greenstein", "cornette_shanks"):
            self.params[0] = g
        elif name == "two_lobe_hg":
            self.params[:3] = (g, g2, weight)
        elif name == "jendersie_deon":
            self.params[:] = jendersie_deon_parameters(diameter_um)
        elif name == "mie":
            self.cos_table, self.values = table if table is not None else mie_table()

    def __call__(self, cos_theta: np.ndarray) -> np.ndarray:
        cos_theta = np.asarray(cos_theta, np.float64)
        return np.vectorize(lambda m: evaluate(self.kind, self.params, self.cos_table, self.values, m))(cos_theta)


def sphere_integral(phase: Phase, n: int = 200001) -> float:
    """2 pi * integral of the phase function over cos(theta), by the trapezoid rule on a grid dense near the
    forward peak (cos_theta = 1 - 2 u^2)."""
    u = np.linspace(0.0, 1.0, n)
    cos_theta = 1.0 - 2.0 * u * u
    values = phase(cos_theta)
    return 2.0 * math.pi * np.trapz(values * 4.0 * u, u)


def mean_cosine(phase: Phase, n: int = 200001) -> float:
    """g = 2 pi * integral of cos(theta) times the phase function, on sphere_integral's grid."""
    u = np.linspace(0.0, 1.0, n)
    cos_theta = 1.0 - 2.0 * u * u
    return float(2.0 * math.pi * np.trapz(phase(cos_theta) * cos_theta * 4.0 * u, u))


# ------------------------------------------------------------------ exact Lorenz-Mie reference

def mie_table(r_eff_um: float = 10.0, v_eff: float = 0.1, wavelength_um: float = 0.55, n_water: float = 1.333,
              n_theta: int = 2400, n_radii: int = 96) -> tuple[np.ndarray, np.ndarray]:
    """Phase function of a gamma distribution of water droplets (effective radius and variance, Hansen and Travis
    1974), by Lorenz-Mie theory (miepython), weighted by scattering cross-section; cached on disk.

    Returns (cos_theta ascending, values in 1/sr), normalised to 1 over the sphere."""
    key = f"{r_eff_um}-{v_eff}-{wavelength_um}-{n_water}-{n_theta}-{n_radii}"
    path = cache_root() / f"mie_phase_{hashlib.sha1(key.encode()).hexdigest()[:12]}.npz"
    if path.exists():
        data = np.load(path)
        return data["cos"], data["values"]
    try:
        import miepython
    except ImportError:
        raise ValueError("the exact Mie phase function needs the miepython package, which this installation "
                         "does not have: choose the Jendersie-d'Eon phase function (the default, its fit) or "
                         "install miepython") from None
    # theta grid: dense near the forward peak.
    t = np.linspace(0.0, 1.0, n_theta)
    theta = math.pi * t ** 2
    cos_theta = np.cos(theta)
    radii = np.linspace(0.5, r_eff_um * (1 + 12 * v_eff), n_radii)
    shape = (1.0 - 3.0 * v_eff) / v_eff
    weights = radii ** shape * np.exp(-radii / (r_eff_um * v_eff))       # number density n(r)
    total = np.zeros_like(cos_theta)
    norm = 0.0
    for r, w in zip(radii, weights):
        x = 2.0 * math.pi * r / wavelength_um
        qext, qsca, qback, g = miepython.efficiencies_mx(n_water, x)
        p = miepython.i_unpolarized(n_water, x, cos_theta, norm="one")          # integrates to 1 over the sphere
        c_sca = math.pi * r * r * qsca * w
        total += c_sca * p
        norm += c_sca
    values = total / norm
    order = np.argsort(cos_theta)
    cos_sorted, values = cos_theta[order], values[order]
    values /= 2.0 * math.pi * np.trapz(values, cos_sorted)
    path.parent.mkdir(parents=True, exist_ok=True)
    np.savez(path, cos=cos_sorted, values=values)
    return cos_sorted, values


# ------------------------------------------------------------------ the light solve's view of the field

def blurred(phase: Phase, radius: float, n_theta: int = 1024) -> tuple[np.ndarray, np.ndarray]:
    """The phase function (a Phase, or the kernels' records.Phase: the same fields) averaged over a cone of
    angular ``radius`` (radians) about each direction, as a table (cos_theta ascending, 1/sr), still normalised:
    blurring the phase function blurs the radiance it is applied to by as much (the two convolutions are one)."""
    t = np.linspace(0.0, 1.0, n_theta)
    theta = np.pi * t * t                       # dense near the forward peak
    nodes, weights = np.polynomial.legendre.leggauss(48)
    out = np.zeros(n_theta)
    _cone_mean(phase.kind, phase.params, phase.cos_table, phase.values, theta, radius, nodes, weights, out)
    cos_theta = np.cos(theta)[::-1].copy()
    out = out[::-1].copy()
    return cos_theta, out / (2.0 * math.pi * np.trapz(out, cos_theta))


@njit(cache=True)
def _cone_mean(kind: int, prm: np.ndarray, cos_table: np.ndarray, values: np.ndarray, theta: np.ndarray,
               radius: float, nodes: np.ndarray, weights: np.ndarray, out: np.ndarray) -> None:
    """out[i]: the mean of the phase function over the cone of ``radius`` about the direction theta[i] from the
    pole: Gauss-Legendre over the angle from the cone's axis (the forward peak, narrower than the cone, gets many
    nodes), weighted by its sine, and the midpoint rule over the azimuth."""
    azimuths = 96
    solid = 1.0 - math.cos(radius)
    for i in range(theta.shape[0]):
        ct, st = math.cos(theta[i]), math.sin(theta[i])
        if solid <= 0.0:                # no cone: the phase function itself
            out[i] = evaluate(kind, prm, cos_table, values, ct)
            continue
        total = 0.0
        for a in range(nodes.shape[0]):
            r = 0.5 * radius * (nodes[a] + 1.0)
            cr, sr = math.cos(r), math.sin(r)
            ring = 0.0
            for b in range(azimuths):
                phi = math.pi * (b + 0.5) / azimuths       # the cone is symmetric about theta's plane
                ring += evaluate(kind, prm, cos_table, values, ct * cr + st * sr * math.cos(phi))
            total += 0.5 * radius * weights[a] * sr * ring / azimuths
        out[i] = total / solid
