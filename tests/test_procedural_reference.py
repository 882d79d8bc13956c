"""The reference mode that evaluates the clouds from the model itself, against the baked grids."""
import copy

import numpy as np
import pytest

from addon.core import bake
from addon.core import model as model_mod
from addon.core import sky as sky_mod
from addon.core.render import from_sky, renderer, volumes

SKY = {"seed": 11, "domain": {"x": [-1200.0, 1200.0], "y": [-1000.0, 1000.0], "z": [0.0, 2600.0], "voxel_size": 40.0},
       "wind": {"velocity": [3.0, 1.0]}, "animation": {"hours_per_frame": 0.01},
       "genres": {"cumulus": {"coverage": 1.0, "shape_scale_xy_m": 900.0},
                  "stratus": {"coverage": {"source": "procedural", "amount": 0.5, "scale_m": 1500.0}}},
       "camera": {"position": [0.0, -3000.0, 300.0], "target": [0.0, 0.0, 1200.0]}}


def make_sky(voxel=40.0, frame=3):
    data = copy.deepcopy(SKY)
    data["domain"]["voxel_size"] = voxel
    return sky_mod.from_dict(data).at_frame(frame)


def test_the_model_gives_the_bake_at_voxel_centres():
    s = make_sky()
    model = model_mod.of_plan(bake.plan(s))
    sigma, mu = bake.bake(s).dense()
    d = s.domain
    rng = np.random.default_rng(0)
    cloudy = np.argwhere(sigma > 0)
    for i, j, k in cloudy[rng.choice(len(cloudy), 300)]:
        x, y, z = (o + (n + 0.5) * d.voxel_size for o, n in zip(d.origin, (i, j, k)))
        got_sigma, got_mu = model_mod.F(model, x, y, z)
        assert got_sigma == pytest.approx(sigma[i, j, k], rel=1e-5, abs=1e-9)
        assert got_mu == pytest.approx(mu[i, j, k], abs=1e-5)
    assert model_mod.F(model, d.x[1] + 10.0, 0.0, 1000.0) == (0.0, 0.0)    # nothing outside the domain


def test_grids_converge_to_the_model_between_voxel_centres():
    rng = np.random.default_rng(1)
    points = np.column_stack([rng.uniform(-1100, 1100, 4000), rng.uniform(-900, 900, 4000),
                              rng.uniform(100, 2500, 4000)])
    errors = []
    for voxel in (80.0, 40.0, 20.0):
        s = make_sky(voxel)
        scene = from_sky.scene(s, procedural=True)
        pk = volumes.pack(scene.volumes)
        grid = np.array([volumes.sample(pk.clouds, *p)[0] for p in points])
        model = np.array([model_mod.F(scene.procedural, *p)[0] for p in points])
        assert model.max() > 0
        errors.append(np.abs(grid - model).mean() / model.mean())
    assert errors[0] > 2.0 * errors[1] > 4.0 * errors[2]          # trilinear: about 2.5x per halving here


def test_model_reference_render_agrees_with_a_fine_grid():
    s = make_sky(40.0)
    scene = from_sky.scene(s, procedural=True)
    outs = []
    for model in (False, True):
        settings = from_sky.settings(s, quality="reference", scattering="paper")    # no photon noise
        settings.procedural = model
        outs.append(renderer.render(scene, settings, 24, 18).rgb)
    grid, model = outs
    assert np.isfinite(model).all() and model.min() >= 0 and model.mean() > 0
    assert np.sqrt(((grid - model) ** 2).mean()) / np.sqrt((model ** 2).mean()) < 0.1


def test_model_rendering_needs_a_scene_made_from_a_sky():
    s = make_sky()
    scene = from_sky.scene(s)                   # no model packed
    settings = from_sky.settings(s, quality="reference")
    settings.procedural = True
    with pytest.raises(ValueError, match="procedural"):
        renderer.render(scene, settings, 4, 4)


def test_command_line_renders_from_the_model(tmp_path):
    import subprocess
    import sys

    from conftest import REPO
    (tmp_path / "sky.toml").write_text('[domain]\nx = [-800.0, 800.0]\ny = [-800.0, 800.0]\nz = [0.0, 2000.0]\n'
                                       'voxel_size = 50.0\n[genres.stratus]\ncoverage = 1.0\n'
                                       '[camera]\nposition = [0.0, -2500.0, 200.0]\ntarget = [0.0, 0.0, 600.0]\n')
    # paper: the reference preset's 32 M photons made most of the test's 15 s, and the model is what is tested here
    proc = subprocess.run([sys.executable, "-m", "addon", "render", tmp_path / "sky.toml", "--procedural",
                           "--scattering", "paper", "--quality", "reference", "--width", "12", "--height", "8", "-q",
                           "-o", tmp_path / "model.exr"], cwd=REPO, capture_output=True, text=True, timeout=600)
    assert proc.returncode == 0, proc.stderr
    assert (tmp_path / "model.exr").stat().st_size > 0
