"""Sky files: the example loads; bad input is rejected with a message that names the field."""
import pytest

from addon.core import sky

EXAMPLES = sky.Path(__file__).resolve().parent.parent / "examples"


def test_quickstart_loads():
    s = sky.load(EXAMPLES / "quickstart.toml")
    assert s.seed == 7
    assert {g.genre for g in s.genres} == {"cumulus", "stratus"}
    assert s.layer("cumulus").species == "mediocris"
    assert s.domain.shape() == (240, 240, 70)
    assert s.layer("stratus").coverage.source == "procedural"


def test_overrides_replace_defaults_and_keep_the_rest():
    s = sky.from_dict({"genres": {"stratus": {"base_m": 250.0, "coverage": 0.4}}})
    layer = s.layer("stratus")
    assert layer.params["base_m"] == 250.0
    assert layer.params["thickness_m"] == sky.genre_table.defaults("stratus")["thickness_m"]
    assert layer.coverage.value == 0.4


def _error(data, tmp_path=None):
    with pytest.raises(sky.SkyFileError) as info:
        sky.from_dict(data, base_dir=tmp_path or sky.Path("."))
    return str(info.value)


@pytest.mark.parametrize("data, field, hint", [
    ({"colour": 1}, "colour", "unknown key"),
    ({"domain": {"voxel": 5}}, "domain.voxel", "allowed here"),
    ({"seed": "seven"}, "seed", "whole number"),
    ({"seed": -1}, "seed", "at least 0"),
    ({"domain": {"voxel_size": 0.0}}, "domain.voxel_size", "at least 0.5"),
    ({"domain": {"x": [5, -5]}}, "domain.x", "below the second"),
    ({"domain": {"z": [0, "high"]}}, "domain.z", "two numbers"),
    ({"sun": {"elevation_deg": 120}}, "sun.elevation_deg", "at most 90"),
    ({"genres": {"cumulonimbu": {}}}, "genres.cumulonimbu", "unknown genre"),
    ({"genres": {"cumulus": {"species": "giganticus"}}}, "genres.cumulus.species", "'mediocris'"),
    ({"genres": {"cumulus": {"sigma": -1.0}}}, "genres.cumulus.sigma", "from 0 to 10"),
    ({"genres": {"cumulus": {"shape_octaves": 2.5}}}, "genres.cumulus.shape_octaves", "whole number"),
    ({"genres": {"cumulus": {"coverage": 1.5}}}, "genres.cumulus.coverage", "at most 1"),
    ({"genres": {"cumulus": {"coverage": {"source": "paint"}}}}, "genres.cumulus.coverage.source", "'image'"),
    ({"genres": {"stratus": {"coverage": {"source": "image"}}}}, "genres.stratus.coverage.image", "required"),
    ({"bake": {"memory_budget_gb": 0}}, "bake.memory_budget_gb", "above 0"),
    ({"terrain": {"source": "mesh"}}, "terrain.source", "'image'"),
])
def test_bad_values_name_the_field(data, field, hint):
    message = _error(data)
    assert message.startswith(field + ":"), message
    assert hint in message


def test_missing_files_are_reported(tmp_path):
    message = _error({"genres": {"cumulus": {"coverage": {"source": "image", "image": "nope.png"}}}}, tmp_path)
    assert "genres.cumulus.coverage.image" in message and "file not found" in message
    message = _error({"terrain": {"source": "image", "image": "dem.exr"}}, tmp_path)
    assert "terrain.image" in message and "file not found" in message


def test_species_can_be_named_in_the_key():
    s = sky.from_dict({"genres": {"cumulus_humilis": {}, "cumulus_congestus": {"coverage": 0.2}}})
    assert [(g.genre, g.species) for g in s.genres] == [("cumulus", "humilis"), ("cumulus", "congestus")]
    assert s.layer("cumulus_congestus").params["thickness_m"] > s.layer("cumulus_humilis").params["thickness_m"]
    assert s.genres[0].number != s.genres[1].number
    assert "cumulus_giganticus" in _error({"genres": {"cumulus_giganticus": {}}})


@pytest.mark.parametrize("override, hint", [
    ({"waist_radius_m": 3600.0}, "larger than waist_radius_m"),
    ({"waist_m": 500.0}, "strictly between"),
    ({"waist_m": 12000.0}, "strictly between"),
    ({"top_m": 850.0}, "at least 100 m above"),
    ({"cells": [[0, "a"]]}, "[x, y] pairs"),
])
def test_degenerate_cumulonimbus_is_rejected(override, hint):
    message = _error({"genres": {"cumulonimbus": override}})
    assert message.startswith("genres.cumulonimbus") and hint in message


def test_file_errors_name_the_file(tmp_path):
    bad = tmp_path / "bad.toml"
    bad.write_text("seed = [")
    with pytest.raises(sky.SkyFileError, match="not valid TOML"):
        sky.load(bad)
    with pytest.raises(sky.SkyFileError, match="not found"):
        sky.load(tmp_path / "absent.toml")
    bad.write_text("[domain]\nvoxel_size = -3\n")
    with pytest.raises(sky.SkyFileError, match=r"bad.toml: domain.voxel_size"):
        sky.load(bad)


@pytest.mark.parametrize("data, field, hint", [
    ({"camera": {"type": "fisheye"}}, "camera.type", "'equirectangular'"),
    ({"camera": {"position": [0, 0]}}, "camera.position", "three numbers"),
    ({"camera": {"target": [0, 0, 1], "rotation_deg": [0, 0, 0]}}, "camera", "not both"),
    ({"camera": {"focal_mm": 0}}, "camera.focal_mm", "at least 0.1"),
    ({"render": {"mode": "fast"}}, "render.mode", "'simplified'"),
    ({"render": {"quality": "ultra"}}, "render.quality", "'reference'"),
    ({"render": {"phase": "kokhanovsky"}}, "render.phase", "'jendersie_deon'"),
    ({"render": {"atmosphere": 1}}, "render.atmosphere", "true or false"),
    ({"render": {"droplet_diameter_um": 100}}, "render.droplet_diameter_um", "at most 50"),
    ({"volumes": {"path": "x.vdb"}}, "volumes", "array of tables"),
])
def test_bad_camera_and_render_settings(data, field, hint):
    message = _error(data)
    assert message.startswith(field) and hint in message


def test_solar_position_matches_the_nrel_spa_example():
    # Reda & Andreas, Solar Position Algorithm (NREL/TP-560-34302, 2008), table A5.1: Golden, Colorado,
    # 2003-10-17 12:30:30 at UTC-7: topocentric zenith 50.11162° with refraction (about 0.016° there, which
    # this algorithm leaves out), azimuth 194.34024°.
    import datetime

    from addon.core import solar_position
    place = solar_position.Place(39.742476, -105.1786, datetime.date(2003, 10, 17), -7.0)
    elevation, azimuth = solar_position.sun_direction(place, 12.5 + 30 / 3600)
    assert 90.0 - elevation == pytest.approx(50.11162 + 0.016, abs=0.01)
    assert azimuth == pytest.approx(194.34024, abs=0.01)
    # On the equator at an equinox the sun passes near the zenith at solar noon and rises due east.
    equator = solar_position.Place(0.0, 0.0, datetime.date(2026, 3, 20), 0.0)
    assert max(solar_position.sun_direction(equator, 12.0 + m / 60)[0] for m in range(-20, 21)) > 89.0
    rising = solar_position.sun_direction(equator, 6.1)
    assert abs(rising[0]) < 2.0 and rising[1] == pytest.approx(90.0, abs=2.0)


def test_a_sky_files_place_and_date_move_the_sun_with_the_hours(tmp_path):
    import datetime
    path = tmp_path / "day.toml"
    path.write_text('[animation]\nframe_start = 1\nframe_end = 13\nstart_hour = 6.0\nhours_per_frame = 1.0\n'
                    '[sun]\nlatitude_deg = 48.85\nlongitude_deg = 2.35\ndate = 2026-06-21\nutc_offset_h = 2.0\n'
                    '[genres.stratus]\ncoverage = 0.5\n')
    day = sky.load(path)
    assert day.sun.place.date == datetime.date(2026, 6, 21)
    morning, noon, evening = (day.at_frame(f).current_sun for f in (1, 8, 13))
    assert morning.elevation_deg < 5.0 < 60.0 < noon.elevation_deg                   # 06:00 and 13:00 in Paris
    assert morning.azimuth_deg < 90.0 < noon.azimuth_deg < 240.0 < evening.azimuth_deg  # east, south, west
    assert evening.elevation_deg > 0.0 and morning.irradiance == day.sun.irradiance
    # The date as a string works too; angles and a place together, or a place without a date, are refused.
    path.write_text('[sun]\nlatitude_deg = 48.85\nlongitude_deg = 2.35\ndate = "2026-06-21"\n')
    assert sky.load(path).sun.place.date == datetime.date(2026, 6, 21)
    for bad, message in (('elevation_deg = 30.0\nlatitude_deg = 1.0\nlongitude_deg = 1.0\ndate = 2026-01-01\n',
                          "not both"),
                         ('latitude_deg = 1.0\nlongitude_deg = 1.0\n', "sun.date: required"),
                         ('latitude_deg = 1.0\nlongitude_deg = 1.0\ndate = "June"\n', "must be a date"),
                         ('latitude_deg = 91.0\nlongitude_deg = 1.0\ndate = 2026-01-01\n', "sun.latitude_deg")):
        path.write_text("[sun]\n" + bad)
        with pytest.raises(sky.SkyFileError, match=message):
            sky.load(path)
