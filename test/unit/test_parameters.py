"""Parameter set: Table 1 defaults, damping ratios (35), YAML files and every error kind."""

import math
import os

import pytest
from vt_dynamics.model.parameters import (DAMPING_RATIO_KEYS, field_metadata, field_names,
                                          ParameterError, VehicleTrackParameters)

CONFIG_PATH = os.path.join(os.path.dirname(os.path.dirname(os.path.dirname(
    os.path.abspath(__file__)))), 'config', 'vehicle.yaml')

#: Table 1 of the paper, as written there (symbol: value in SI units).
TABLE_1 = {
    'carbody_mass_kg': 34320.0,
    'carbody_bending_stiffness_nm2': 3.2e9,
    'carbody_length_m': 26.4,
    'carbody_semi_wheelbase_m': 19.0 / 2.0,
    'carbody_gyration_radius_m': 7.6,
    'carbody_modal_damping_ratio': 0.015,
    'secondary_stiffness_vehicle_n_per_m': 2.4e6,
    'secondary_pitch_stiffness_bogie_nm_per_rad': 1.6e6,
    'secondary_damping_vehicle_ns_per_m': 68.88e3,
    'secondary_pitch_damping_bogie_nms_per_rad': 2.87e3,
    'bogie_mass_kg': 3200.0,
    'bogie_gyration_radius_m': 0.8,
    'bogie_semi_wheelbase_m': 2.56 / 2.0,
    'primary_stiffness_bogie_n_per_m': 4.4e6,
    'primary_damping_bogie_ns_per_m': 52.21e3,
    'wheelset_mass_kg': 1686.0,
    'track_mass_kg': 180.0,
    'track_stiffness_axle_n_per_m': 170e6,
    'track_damping_axle_ns_per_m': 52e3,
    'contact_stiffness_axle_n_per_m': 3000e6,
}


def test_table_1_defaults():
    params = VehicleTrackParameters()
    for name, value in TABLE_1.items():
        assert getattr(params, name) == pytest.approx(value, rel=1e-12), name
    assert params.carbody_bending_modes == 2
    # Per-element values: 4k_zc, 2k_thc, 4k_zb, 2k_zr, 2k_H divided as Table 1 states.
    assert params.k_zc == pytest.approx(0.6e6)
    assert params.k_thc == pytest.approx(0.8e6)
    assert params.k_zb == pytest.approx(1.1e6)
    assert params.k_zr == pytest.approx(85e6)
    assert params.k_h == pytest.approx(1.5e9)
    assert params.carbody_pitch_inertia_kgm2 == pytest.approx(34320.0 * 7.6 ** 2)
    assert params.axle_offsets_m == pytest.approx((10.78, 8.22, -8.22, -10.78))
    assert params.axle_distances_behind_front_m == pytest.approx((0.0, 2.56, 19.0, 21.56))


def test_damping_ratios_eq35_both_ways():
    params = VehicleTrackParameters()
    # (35) written out: zeta = 4c / (2 sqrt(4k m)).
    assert params.primary_damping_ratio == pytest.approx(
        52.21e3 / (2.0 * math.sqrt(4.4e6 * 3200.0)), rel=1e-12)
    assert params.secondary_damping_ratio == pytest.approx(
        68.88e3 / (2.0 * math.sqrt(2.4e6 * 34320.0)), rel=1e-12)
    assert round(params.primary_damping_ratio, 2) == 0.22
    assert round(params.secondary_damping_ratio, 2) == 0.12
    # And back: a ratio gives the coefficient, keeping the stiffness.
    varied = params.with_damping_ratios(primary=0.09, secondary=0.3)
    assert varied.primary_damping_ratio == pytest.approx(0.09, rel=1e-12)
    assert varied.secondary_damping_ratio == pytest.approx(0.3, rel=1e-12)
    assert varied.primary_damping_bogie_ns_per_m == pytest.approx(
        2.0 * 0.09 * math.sqrt(4.4e6 * 3200.0), rel=1e-12)
    round_trip = params.with_damping_ratios(primary=params.primary_damping_ratio,
                                            secondary=params.secondary_damping_ratio)
    assert round_trip.primary_damping_bogie_ns_per_m == pytest.approx(52.21e3, rel=1e-12)
    assert round_trip.secondary_damping_vehicle_ns_per_m == pytest.approx(68.88e3, rel=1e-12)


def test_with_damping_ratios_keeps_stiffness_and_everything_else():
    params = VehicleTrackParameters()
    varied = params.with_damping_ratios(primary=0.05)
    changed = [name for name in field_names() if getattr(varied, name) != getattr(params, name)]
    assert changed == ['primary_damping_bogie_ns_per_m']
    varied = params.with_damping_ratios(secondary=0.2)
    changed = [name for name in field_names() if getattr(varied, name) != getattr(params, name)]
    assert changed == ['secondary_damping_vehicle_ns_per_m']
    for bad in (0.0, -0.1, math.nan, math.inf, True, '0.1'):
        with pytest.raises(ParameterError, match='primary_damping_ratio'):
            params.with_damping_ratios(primary=bad)


def test_yaml_round_trip(tmp_path):
    params = VehicleTrackParameters(wheelset_mass_kg=1400.0, carbody_bending_modes=3,
                                    bogie_semi_wheelbase_m=1.15)
    path = tmp_path / 'vehicle.yaml'
    params.to_yaml(str(path))
    assert VehicleTrackParameters.from_yaml(str(path)) == params
    assert [p.name for p in tmp_path.iterdir()] == ['vehicle.yaml']  # no temp file left
    assert 'vehicle_track:' in path.read_text()


def test_flat_and_ros_params_file_forms(tmp_path):
    flat = tmp_path / 'flat.yaml'
    flat.write_text('wheelset_mass_kg: 1600.0\ncarbody_semi_wheelbase_m: 10.5\n')
    loaded = VehicleTrackParameters.from_yaml(str(flat))
    assert loaded == VehicleTrackParameters(wheelset_mass_kg=1600.0,
                                            carbody_semi_wheelbase_m=10.5)
    ros = tmp_path / 'ros.yaml'
    ros.write_text('dynamics_node:\n  ros__parameters:\n    rate_hz: 1000.0\n'
                   '    wheelset_mass_kg: 1800.0\n')
    assert VehicleTrackParameters.from_yaml(str(ros)) == VehicleTrackParameters(
        wheelset_mass_kg=1800.0)
    empty = tmp_path / 'empty.yaml'
    empty.write_text('')
    assert VehicleTrackParameters.from_yaml(str(empty)) == VehicleTrackParameters()


def test_shipped_config_is_table_1():
    """config/vehicle.yaml is a ROS parameters file with the damping as the ratios (35)."""
    shipped = VehicleTrackParameters.from_yaml(CONFIG_PATH)
    defaults = VehicleTrackParameters()
    for name in field_names():
        if name in DAMPING_RATIO_KEYS.values():
            # zeta_b = 0.22 and zeta_c = 0.12 are Table 1's coefficients to 6 digits.
            assert getattr(shipped, name) == pytest.approx(getattr(defaults, name), rel=1e-5)
        else:
            assert getattr(shipped, name) == getattr(defaults, name), name
    text = open(CONFIG_PATH, encoding='utf-8').read()
    assert text.count('ros__parameters:') == 1
    for name in field_names():
        assert (f'    {name}: ' in text) == (name not in DAMPING_RATIO_KEYS.values())
    for name in DAMPING_RATIO_KEYS:
        assert f'    {name}: ' in text


@pytest.mark.parametrize('name, value, fragment', [
    ('carbody_mass_kg', 0.0, 'out of range'),
    ('carbody_mass_kg', -34320.0, 'out of range'),
    ('primary_stiffness_bogie_n_per_m', -1.0, 'out of range'),
    ('contact_stiffness_axle_n_per_m', 0.0, 'out of range'),
    ('carbody_length_m', 0.0, 'out of range'),
    ('bogie_semi_wheelbase_m', -1.28, 'out of range'),
    ('carbody_modal_damping_ratio', 1.5, 'out of range'),
    ('track_mass_kg', math.nan, 'finite'),
    ('wheelset_mass_kg', math.inf, 'finite'),
    ('bogie_mass_kg', True, 'must be a number'),
    ('bogie_mass_kg', '3200', 'must be a number'),
    ('carbody_bending_modes', 2.0, 'integer'),
    ('carbody_bending_modes', 0, 'out of range'),
])
def test_invalid_values_name_field_and_value(name, value, fragment):
    with pytest.raises(ParameterError) as info:
        VehicleTrackParameters(**{name: value})
    message = str(info.value)
    assert name in message
    assert repr(value) in message
    assert fragment in message
    assert isinstance(info.value, ValueError)


def test_zero_damping_is_allowed_where_inclusive():
    params = VehicleTrackParameters(primary_damping_bogie_ns_per_m=0.0,
                                    track_damping_axle_ns_per_m=0.0)
    assert params.primary_damping_ratio == 0.0
    assert field_metadata('primary_damping_bogie_ns_per_m')['minimum_inclusive']


def test_geometry_relations():
    with pytest.raises(ParameterError) as info:
        VehicleTrackParameters(bogie_semi_wheelbase_m=9.5)
    assert 'bogie_semi_wheelbase_m = 9.5' in str(info.value)
    assert 'carbody_semi_wheelbase_m = 9.5' in str(info.value)
    with pytest.raises(ParameterError) as info:
        VehicleTrackParameters(carbody_semi_wheelbase_m=13.2)
    assert 'carbody_semi_wheelbase_m = 13.2' in str(info.value)
    assert '13.2' in str(info.value) and 'carbody_length_m' in str(info.value)
    VehicleTrackParameters(carbody_semi_wheelbase_m=13.1)  # just inside is fine


def test_file_errors(tmp_path):
    unknown = tmp_path / 'unknown.yaml'
    unknown.write_text('vehicle_track:\n  wheelset_mass: 1600.0\n')
    with pytest.raises(ParameterError, match=r"unknown parameter\(s\) \['wheelset_mass'\]"):
        VehicleTrackParameters.from_yaml(str(unknown))
    invalid = tmp_path / 'invalid.yaml'
    invalid.write_text('vehicle_track: [1, 2\n')
    with pytest.raises(ParameterError, match='not valid YAML') as info:
        VehicleTrackParameters.from_yaml(str(invalid))
    assert '\n' not in str(info.value) and 'invalid.yaml' in str(info.value)
    missing = tmp_path / 'missing.yaml'
    with pytest.raises(ParameterError, match='cannot read parameter file') as info:
        VehicleTrackParameters.from_yaml(str(missing))
    assert 'missing.yaml' in str(info.value)
    bad_value = tmp_path / 'bad_value.yaml'
    bad_value.write_text('vehicle_track:\n  wheelset_mass_kg: -5.0\n')
    with pytest.raises(ParameterError) as info:
        VehicleTrackParameters.from_yaml(str(bad_value))
    assert 'bad_value.yaml' in str(info.value) and 'wheelset_mass_kg = -5.0' in str(info.value)
    string_value = tmp_path / 'string_value.yaml'
    string_value.write_text('vehicle_track:\n  wheelset_mass_kg: heavy\n')
    with pytest.raises(ParameterError, match="wheelset_mass_kg = 'heavy'"):
        VehicleTrackParameters.from_yaml(str(string_value))
    not_mapping = tmp_path / 'list.yaml'
    not_mapping.write_text('- 1\n- 2\n')
    with pytest.raises(ParameterError, match='expected a mapping'):
        VehicleTrackParameters.from_yaml(str(not_mapping))


def test_replace_rejects_unknown_fields():
    with pytest.raises(ParameterError, match='axle_mass'):
        VehicleTrackParameters().replace(axle_mass=1600.0)
