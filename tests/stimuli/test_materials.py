"""Materials: bounds, reduced coefficients (first-order similarity) and the paper's warped Halton sampling."""

import math

import numpy as np
import pandas as pd
import pytest

from translucency.errors import InputFileError, StimulusError
from translucency.stimuli import Material, MaterialSampler, read_materials_csv, sample_materials, write_materials_csv


@pytest.mark.parametrize(
    "field,value",
    [
        ("roughness", 0.005),
        ("roughness", 0.61),
        ("sigma_t", 0.001),
        ("sigma_t", 1e5),
        ("albedo", -0.1),
        ("albedo", 1.01),
        ("g", 1.0),
        ("g", -1.0),
        ("sigma_t", float("nan")),
    ],
)
def test_bounds_are_enforced_and_named(field, value):
    params = dict(roughness=0.1, sigma_t=1.0, albedo=0.5, g=0.0)
    params[field] = value
    with pytest.raises(StimulusError, match=field):
        Material(**params)


def test_a_parameter_that_is_no_finite_number_is_named_as_given():
    base = dict(roughness=0.1, sigma_t=10.0, albedo=0.5, g=0.0)
    with pytest.raises(StimulusError, match=r"^material sigma_t=nan is not finite$"):
        Material(**{**base, "sigma_t": np.float64("nan")})  # a NumPy number reads as a number
    with pytest.raises(StimulusError, match=r"^material albedo='inf' is not finite$"):
        Material(**{**base, "albedo": "inf"})  # text as written
    with pytest.raises(StimulusError, match=r"^material g='x' is not a number$"):
        Material(**{**base, "g": "x"})


def test_bounds_are_inclusive_where_documented():
    Material(roughness=0.01, sigma_t=0.01, albedo=0.0, g=-0.999)
    Material(roughness=0.6, sigma_t=10000, albedo=1.0, g=0.999)


def test_reduced_coefficients_follow_first_order_similarity():
    m = Material(roughness=0.2, sigma_t=40.0, albedo=0.8, g=0.6)
    sigma_s_reduced = 0.8 * 40.0 * (1 - 0.6)
    sigma_t_reduced = 40.0 * (1 - 0.8 * 0.6)
    assert math.isclose(m.sigma_t_reduced, sigma_t_reduced)
    assert math.isclose(m.albedo_reduced, sigma_s_reduced / sigma_t_reduced)
    # Isotropic scattering: reduced = plain.
    iso = Material(roughness=0.2, sigma_t=40.0, albedo=0.8, g=0.0)
    assert math.isclose(iso.sigma_t_reduced, 40.0) and math.isclose(iso.albedo_reduced, 0.8)


def test_sampler_is_reproducible_by_seed_and_differs_across_seeds():
    a = [m.as_array() for m in sample_materials(8, seed=3)]
    b = [m.as_array() for m in sample_materials(8, seed=3)]
    c = [m.as_array() for m in sample_materials(8, seed=4)]
    np.testing.assert_array_equal(a, b)
    assert not np.allclose(a, c)


def test_warps_map_the_unit_cube_onto_the_stated_ranges():
    s = MaterialSampler()
    corners = np.array([[0.0, 0.0, 0.0, 0.0], [1.0, 1.0, 1.0, 1.0]])
    lo, hi = s.warp(corners)
    # sigma_t = xi^-5 is decreasing: u=0 gives the largest extinction.
    assert math.isclose(lo[1], 10000.0, rel_tol=1e-9) and math.isclose(hi[1], 0.01, rel_tol=1e-9)
    assert (lo[0], hi[0]) == pytest.approx((0.01, 0.6))
    assert (lo[2], hi[2]) == (0.0, 1.0)
    assert (lo[3], hi[3]) == pytest.approx((-0.99, 0.99))


def test_warps_skew_albedo_and_extinction_low_as_the_paper_says():
    mats = sample_materials(512, seed=0)
    albedo = np.array([m.albedo for m in mats])
    sigma_t = np.array([m.sigma_t for m in mats])
    # albedo = xi^5: P(albedo < 0.5) = 0.5^(1/5) = 0.87.
    assert abs(np.mean(albedo < 0.5) - 0.5**0.2) < 0.03
    # sigma_t = xi^-5, xi uniform on [10000^-0.2, 0.01^-0.2]: P(sigma_t < 1) = (2.512 - 1) / (2.512 - 0.158).
    xi_lo, xi_hi = 10000**-0.2, 0.01**-0.2
    assert abs(np.mean(sigma_t < 1.0) - (xi_hi - 1.0) / (xi_hi - xi_lo)) < 0.03


def test_sampler_rejects_bad_configuration():
    with pytest.raises(StimulusError, match="g_range"):
        MaterialSampler(g_range=(-1.0, 0.5))
    with pytest.raises(StimulusError, match="sigma_t_range"):
        MaterialSampler(sigma_t_range=(0.001, 10.0))
    with pytest.raises(StimulusError, match="at least 1"):
        MaterialSampler().sample(0)


def test_materials_csv_round_trip_and_errors(tmp_path):
    mats = sample_materials(3, seed=2)
    path = write_materials_csv(tmp_path / "materials.csv", mats)
    ids, back = read_materials_csv(path)
    assert ids == ["m000", "m001", "m002"]
    np.testing.assert_allclose([m.as_array() for m in back], [m.as_array() for m in mats], rtol=1e-12)

    frame = pd.read_csv(path)
    frame.drop(columns="g").to_csv(tmp_path / "no_g.csv", index=False)
    with pytest.raises(InputFileError, match=r"no_g.csv lacks column\(s\) g"):
        read_materials_csv(tmp_path / "no_g.csv")

    frame.loc[1, "albedo"] = 1.5
    frame.to_csv(tmp_path / "bad.csv", index=False)
    with pytest.raises(StimulusError, match=r"bad.csv row 2: material albedo=1.5"):
        read_materials_csv(tmp_path / "bad.csv")

    with pytest.raises(InputFileError, match="not found"):
        read_materials_csv(tmp_path / "missing.csv")


def test_from_mapping_reads_the_four_parameters_and_names_where_it_failed():
    row = pd.Series({"material_id": "m001", "roughness": 0.1, "sigma_t": np.float64(10.0), "albedo": 0.9, "g": 0.5})
    assert Material.from_mapping(row) == Material(0.1, 10.0, 0.9, 0.5)
    assert Material.from_mapping({"roughness": 0.1, "sigma_t": 10, "albedo": 0.9, "g": 0.5}, where="x") == Material(
        0.1, 10.0, 0.9, 0.5
    )
    with pytest.raises(StimulusError, match=r"^targets\.json target t1: material sigma_t=0\.0 is out of range") as info:
        Material.from_mapping(
            {"roughness": 0.1, "sigma_t": 0.0, "albedo": 0.9, "g": 0.5}, where="targets.json target t1"
        )
    assert "\n" not in str(info.value)
    with pytest.raises(StimulusError, match=r"^grid\.csv row 2: material has no albedo, g \(it needs roughness"):
        Material.from_mapping({"roughness": 0.1, "sigma_t": 1.0}, where="grid.csv row 2")
    with pytest.raises(StimulusError, match=r"^material g=1\.0 is out of range"):
        Material.from_mapping({"roughness": 0.1, "sigma_t": 1.0, "albedo": 0.5, "g": 1.0})
