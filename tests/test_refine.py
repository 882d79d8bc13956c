"""The camera pass's adaptive refinement (render/refine.py): which pixels it traces, and what it gives."""
import numpy as np
import pytest

from addon.core.render import integrator as it
from addon.core.render import refine
from addon.core.render import renderer as R
from addon.core.render import volumes as V


def test_the_lattice_is_the_even_rows_and_the_last():
    assert refine.lattice(5).tolist() == [True, False, True, False, True]
    assert refine.lattice(4).tolist() == [True, False, True, True]
    assert refine.lattice(1).tolist() == [True]


def _pixels(rgb, cloud=1.0, depth=np.inf):
    """Lattice neighbours (4, N, channels) of one pixel from four RGB values."""
    out = np.zeros((4, 1, it.IMAGE_CHANNELS))
    out[:, 0, :3] = rgb
    out[:, 0, it.CLOUD_TRANSMITTANCE] = cloud
    out[:, 0, it.DEPTH] = depth
    return out


def test_neighbours_agree_within_the_tolerance_only():
    base = np.array([1.0, 0.8, 0.5])
    assert refine.agree(_pixels([base, base, base, base * 1.009]), 0.01)[0]
    assert not refine.agree(_pixels([base, base, base, base * 1.02]), 0.01)[0]
    # A dim channel is judged against 2 % of the brightest one, not against itself.
    dim = np.array([[1.0, 1.0, 1e-4], [1.0, 1.0, 2e-4], [1.0, 1.0, 1e-4], [1.0, 1.0, 1e-4]])
    assert refine.agree(_pixels(dim), 0.01)[0]
    assert not refine.agree(_pixels(np.zeros(3) + [[0.0], [0.0], [0.0], [1.0]]), 0.01)[0]
    assert not refine.agree(_pixels([base] * 4, cloud=np.array([1.0, 1.0, 1.0, 0.98])), 0.01)[0]


def test_depths_agree_when_close_or_all_infinite():
    base = [np.ones(3)] * 4
    assert refine.agree(_pixels(base, depth=np.array([1000.0, 1005.0, 1000.0, 1000.0])), 0.01)[0]
    assert not refine.agree(_pixels(base, depth=np.array([1000.0, 1500.0, 1000.0, 1000.0])), 0.01)[0]
    assert not refine.agree(_pixels(base, depth=np.array([1000.0, np.inf, 1000.0, 1000.0])), 0.01)[0]
    assert refine.agree(_pixels(base), 0.01)[0]


def _band_render(function, height, width, tolerance, band, levels=1):
    """A refinement in bands of an image whose traced pixels are function(row, column)."""
    image = np.zeros((height, width, it.IMAGE_CHANNELS))
    refinement = refine.Refinement((height, width), tolerance, levels)
    calls = np.zeros((height, width), int)

    def trace(pixels):
        j, i = pixels[:, 0], pixels[:, 1]
        image[j, i] = function(j, i)
        calls[j, i] += 1

    count = sum(refinement.band(image, row0, min(height, row0 + band), trace) for row0 in range(0, height, band))
    assert refinement.done.all()
    return image, calls, count


def _gradient_with_an_edge(j, i):
    out = np.zeros((j.size, it.IMAGE_CHANNELS))
    out[:, :3] = (1.0 + 0.001 * i + 0.002 * j)[:, None] * [1.0, 0.9, 0.7]
    out[i >= 20, :3] *= 3.0                         # an edge between columns 19 and 20
    out[:, it.CLOUD_TRANSMITTANCE] = 1.0
    out[:, it.DEPTH] = np.inf
    return out


@pytest.mark.parametrize("levels", [1, 2, 3])
@pytest.mark.parametrize("band", [1, 3, 16])
def test_a_band_interpolates_smooth_pixels_and_traces_edges(band, levels):
    height, width = 24, 31                  # the last row is odd: on the lattices too
    image, calls, count = _band_render(_gradient_with_an_edge, height, width, 0.01, band, levels)
    j, i = np.mgrid[0:height, 0:width]
    exact = _gradient_with_an_edge(j.ravel(), i.ravel()).reshape(height, width, -1)
    assert calls.max() == 1 and count == calls.sum()          # every pixel traced once at most
    assert np.all(calls[refine.lattice(height, levels)][:, refine.lattice(width, levels)] == 1)
    assert np.all(calls[:, 19] == 1)                            # beside the edge: traced
    assert np.all(calls[:, 17] == 0)                            # between columns that agree: not
    assert count < 0.4 * height * width
    # The gradient is linear: the bilinear means of lattice neighbours are exact.
    np.testing.assert_allclose(image[..., :3], exact[..., :3], rtol=1e-12)
    assert np.all(np.isinf(image[..., it.DEPTH]))


def test_level_zero_traces_every_pixel_once():
    image, calls, count = _band_render(_gradient_with_an_edge, 24, 31, 0.01, 5, levels=0)
    assert np.all(calls == 1) and count == 24 * 31


def test_coarser_lattices_trace_fewer_pixels_of_a_smooth_image():
    counts = [_band_render(_gradient_with_an_edge, 64, 64, 0.05, 16, levels)[2] for levels in (1, 2, 3)]
    assert counts[0] > counts[1] > counts[2]


def test_brackets_are_the_nearest_lattice_rows():
    below, above, weight = refine.brackets(7, 2)                # lattice 2 of 7 rows: 0, 4, 6
    assert below.tolist() == [0, 0, 0, 0, 4, 4, 6]
    assert above.tolist() == [0, 4, 4, 4, 4, 6, 6]
    np.testing.assert_allclose(weight, [0, 0.25, 0.5, 0.75, 0, 0.5, 0])


@pytest.mark.parametrize("levels", [1, 2])
def test_the_bands_do_not_change_the_image(levels):
    a, _, _ = _band_render(_gradient_with_an_edge, 23, 31, 0.01, 3, levels)
    b, _, _ = _band_render(_gradient_with_an_edge, 23, 31, 0.01, 16, levels)
    assert np.array_equal(a, b)


def _cloud_scene():
    n = 24
    x, y, z = np.meshgrid(*[np.linspace(-1.0, 1.0, n)] * 3, indexing="ij")
    sigma = np.where(x * x + y * y + z * z < 0.8, 0.02, 0.0).astype(np.float32)
    m = np.diag([50.0, 50.0, 50.0, 1.0])
    m[:3, 3] = (-575.0, 3000.0, 1500.0)
    volume = V.CloudVolume.from_dense(sigma, np.ones_like(sigma), m, "ball")
    camera = R.Camera.look_at((0.0, 0.0, 200.0), (0.0, 3600.0, 2000.0), focal_mm=60.0)
    return R.RenderScene(camera, R.Sun(35.0, 120.0), [volume])


def test_a_refined_render_keeps_the_traced_image():
    scene = _cloud_scene()
    every = R.render(scene, R.RenderSettings(quality="draft", preset_overrides={"pixel_step": 1,
                                                                              "refine_tolerance": 0.0}), 96, 64)
    settings = R.RenderSettings(quality="draft", preset_overrides={"pixel_step": 1, "refine_tolerance": 0.02})
    refined = R.render(scene, settings, 96, 64, tile_rows=16)
    assert every.stats["traced_share"] == 1.0
    assert 0.25 < refined.stats["traced_share"] < 0.8
    assert (every.transmittance < 0.5).mean() > 0.1             # the cloud fills part of the image
    rmse = np.sqrt(((refined.rgb - every.rgb) ** 2).mean() / (every.rgb ** 2).mean())
    assert rmse < 0.005
    assert np.abs(refined.transmittance - every.transmittance).mean() < 2e-4
    again = R.render(scene, settings, 96, 64, tile_rows=5)      # other bands, the same image
    assert np.array_equal(again.rgb, refined.rgb) and np.array_equal(again.depth, refined.depth)
