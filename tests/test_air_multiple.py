"""The air's multiple scattering (atmosphere.py's Psi_ms table) against the independent Monte Carlo of the same
atmosphere (benchmarks/air_path_tracer.py), and the table's own properties."""
import numpy as np
import pytest

from addon.core.render import atmosphere as atm
from addon.core.render import renderer as R
from addon.core.sky import Camera, Sun
from benchmarks import air_path_tracer
from benchmarks.clear_sky import directions

EYE = np.array([0.0, 0.0, 1.0])
SUN_ELEVATION = 30.0
VIEWS = {name: v for name, v in directions(0.0).items() if name in ("zenith", "towards 20", "across 5", "away 45")}


def engine_sky(view: np.ndarray, scattering: str) -> np.ndarray:
    camera = Camera.look_at(tuple(EYE), tuple(EYE + 1000.0 * view), focal_mm=500.0)
    scene = R.RenderScene(camera, Sun(SUN_ELEVATION, 0.0, 1.0), [], None)
    return R.render(scene, R.RenderSettings(sun_disk=False, ground=False, scattering=scattering), 2, 2).rgb.reshape(
        -1, 3).mean(axis=0)


@pytest.fixture(scope="module")
def skies() -> dict[str, tuple]:
    sun = Sun(SUN_ELEVATION, 0.0, 1.0).direction()
    out = {}
    for name, v in VIEWS.items():
        view = np.array(v) / np.linalg.norm(v)
        out[name] = (air_path_tracer.sky_radiance(EYE, view, sun, 0.0, paths=100_000, seed=5),
                     engine_sky(view, "paper"), engine_sky(view, "multiple"))
    return out


@pytest.mark.parametrize("name", list(VIEWS))
def test_the_clear_sky_with_the_table_matches_every_order_of_the_monte_carlo(skies, name):
    (first, higher, error), paper, multiple = skies[name]
    total = first + higher
    assert (error < 0.02 * total).all()                         # the reference's own noise
    np.testing.assert_allclose(paper, first, rtol=0.04)         # the first order is the paper's sky
    assert paper[2] < 0.85 * total[2]                           # single scattering misses a blue sixth
    np.testing.assert_allclose(multiple, total, rtol=0.06)      # the table brings them


def test_the_table_is_finite_non_negative_and_grows_with_the_ground_albedo():
    lut = atm.transmittance_lut()
    black, grey, white = (atm.multiple_scattering_lut(lut, np.full(3, a)) for a in (0.0, 0.3, 1.0))
    assert black.shape == (atm.MS_HEIGHTS, atm.MS_ANGLES, 3)
    assert np.isfinite(white).all() and black.min() >= 0.0
    assert (grey >= black).all() and (white >= grey).all()
    day = atm.MS_ANGLES // 2 + 2                                # the sun above the horizon
    assert (white[:4, day:] > black[:4, day:]).all()            # the lit ground brightens the low air
    assert black[:, day:].max() > 0.0 and (black[:, day:, 2] > black[:, day:, 0]).all()   # blue above red


def test_the_ground_albedo_brightens_the_multiple_models_sky_and_not_the_papers():
    """The table takes the ground's albedo (light the ground sends back up); the paper's sky, the air's single
    scattering, does not depend on it."""
    view = np.array(VIEWS["zenith"]) / np.linalg.norm(VIEWS["zenith"])
    camera = Camera.look_at(tuple(EYE), tuple(EYE + 1000.0 * view), focal_mm=500.0)
    scene = R.RenderScene(camera, Sun(SUN_ELEVATION, 0.0, 1.0), [], None)

    def zenith(scattering: str, albedo: float) -> np.ndarray:
        settings = R.RenderSettings(sun_disk=False, ground_albedo=(albedo,) * 3, scattering=scattering)
        return R.render(scene, settings, 2, 2).rgb.mean(axis=(0, 1))

    np.testing.assert_array_equal(zenith("paper", 0.0), zenith("paper", 0.6))
    dark, light = zenith("multiple", 0.0), zenith("multiple", 0.6)
    assert (light > 1.05 * dark).all()
    np.testing.assert_allclose(dark, engine_sky(view, "multiple"), rtol=1e-12)   # ground off: a black ground
