"""
The Hertz contact law of the engine: its constants, its solve, and its live/offline bits.

The validation against Radau is ``test_hertz_validation``; here the law itself (C_H from the
static load and k_H), the agreement with the linear law for small motions, that the linear law's
path is untouched by the option, and that the Hertz path gives the same bits whichever way the
samples arrive, through a lift-off and the refined steps.
"""

import numpy as np
import pytest

from vt_dynamics.engine import EngineError, StreamingEngine
from vt_dynamics.engine.hertz_contact import HertzForceModel, HertzLaw
from vt_dynamics.model.irregularity import synthesise_ore_profile
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.studies.isolated_defect import v_dip_z_m

PARAMS = VehicleTrackParameters()
SPEED_MPS = 250.0 / 3.6


def ore_run(length_m=250.0, seed=3):
    profile = synthesise_ore_profile(length_m + 50.0, seed=seed)
    chainage, z = profile.sample_uniform(0.25, length_m)
    return np.round(chainage / SPEED_MPS * 1e9).astype(np.int64), chainage, z


def joint_run(alpha_rad=0.01, speed_mps=200.0 / 3.6, length_m=34.0, spacing_m=0.01):
    chainage = spacing_m * np.arange(int(round(length_m / spacing_m)) + 1)
    z = v_dip_z_m(chainage, 30.0, 1.0, alpha_rad)
    return np.round(chainage / speed_mps * 1e9).astype(np.int64), chainage, z


def test_law_constants_give_the_static_load_and_the_papers_tangent_stiffness():
    law = HertzLaw.from_params(PARAMS)
    q0, k_h = PARAMS.static_wheel_load_n, PARAMS.k_h
    assert law.static_compression_m == pytest.approx(1.5 * q0 / k_h, rel=1e-15)
    assert law.total_force_n(law.static_compression_m) == pytest.approx(q0, rel=1e-13)
    # Tangent stiffness at delta_0 by a central difference: k_H.
    h = 1e-9
    slope = (law.total_force_n(law.static_compression_m + h)
             - law.total_force_n(law.static_compression_m - h)) / (2 * h)
    assert slope == pytest.approx(k_h, rel=1e-6)
    # Table 1: 58.2 um and 1.31e11 N/m^1.5.
    assert law.static_compression_m == pytest.approx(58.18e-6, rel=1e-3)
    assert law.coefficient_n_per_m15 == pytest.approx(1.31e11, rel=5e-3)
    # Unilateral: no force, and no pull, off the rail.
    assert law.total_force_n(-1e-6) == 0.0
    assert law.dynamic_force_n(-law.static_compression_m - 1e-6) == -q0


def test_unknown_contact_law_is_refused_with_a_clear_error():
    with pytest.raises(EngineError, match="contact = 'hertzian' must be one of linear, hertz"):
        StreamingEngine(PARAMS, contact='hertzian')


def test_linear_law_is_the_default_and_its_bits_are_unchanged():
    stamps, chainage, z = ore_run()
    default = StreamingEngine(PARAMS).push(stamps, chainage, z)
    linear = StreamingEngine(PARAMS, contact='linear')
    assert linear.contact == 'linear' and type(linear.model).__name__ == 'DiscreteForceModel'
    out = linear.push(stamps, chainage, z)
    assert np.array_equal(out.forces_n, default.forces_n)
    assert np.array_equal(out.accelerations_up_mps2, default.accelerations_up_mps2)


def test_small_motions_agree_with_the_linear_law():
    """ORE low at 250 km/h: dQ ~ 2 kN of 58 kN; the laws differ at second order only."""
    stamps, chainage, z = ore_run()
    linear = StreamingEngine(PARAMS).push(stamps, chainage, z)
    hertz = StreamingEngine(PARAMS, contact='hertz').push(stamps, chainage, z)
    assert np.array_equal(hertz.stamps_ns, linear.stamps_ns)
    rms = np.sqrt(np.mean(linear.forces_n ** 2, axis=0))
    assert np.all(rms > 1000.0)
    # Second order: (dQ / Q0) / 4 of dQ, about 1e-2 of the RMS at the peaks, far less on average.
    assert np.max(np.abs(hertz.forces_n - linear.forces_n)) < 0.01 * np.max(rms)
    assert np.max(np.abs(hertz.forces_n - linear.forces_n)) > 0.0  # a different law
    np.testing.assert_allclose(np.sqrt(np.mean(hertz.forces_n ** 2, axis=0)), rms, rtol=1e-4)


def test_hertz_gives_the_same_bits_live_and_in_bulk_through_a_lift_off():
    stamps, chainage, z = joint_run()
    bulk = StreamingEngine(PARAMS, contact='hertz').push(stamps, chainage, z)
    live = StreamingEngine(PARAMS, contact='hertz')
    outputs = [live.push_sample(*sample)
               for sample in zip(stamps.tolist(), chainage.tolist(), z.tolist())]
    forces = np.concatenate([o.forces_n for o in outputs if o.stamps_ns.size])
    accelerations = np.concatenate([o.accelerations_up_mps2 for o in outputs
                                    if o.stamps_ns.size])
    assert np.array_equal(forces, bulk.forces_n)
    assert np.array_equal(accelerations, bulk.accelerations_up_mps2)
    # The run lifts the leading wheel: exactly zero total force, never a pull.
    total = PARAMS.static_wheel_load_n + bulk.forces_n
    assert np.count_nonzero(total[:, 0] == 0.0) > 10
    assert total.min() == 0.0


def test_rebuild_keeps_the_hertz_forces_continuous():
    stamps, chainage, z = ore_run(150.0)
    engine = StreamingEngine(PARAMS, contact='hertz')
    half = stamps.size // 2
    before = engine.push(stamps[:half], chainage[:half], z[:half])
    engine.set_parameters(PARAMS.with_damping_ratios(primary=0.3))
    after = engine.push(stamps[half:], chainage[half:], z[half:])
    jump = np.abs(after.forces_n[0] - before.forces_n[-1])
    step = np.max(np.abs(np.diff(before.forces_n, axis=0)), axis=0)
    assert np.all(jump < 3.0 * step), (jump, step)


def test_hertz_model_refuses_a_wrong_input_shape():
    model = HertzForceModel(PARAMS, 1e-3, substeps=5)
    with pytest.raises(ValueError, match='eta_m must have shape'):
        model.run(np.zeros((7, 4)))
    assert model.run(np.zeros((0, 4))).shape == (0, 7)


def test_fleet_summary_counts_hertz_lift_off_as_unloaded():
    """Under the Hertz law a lift-off is Q0 + dQ = 0 exactly; the summary counts it."""
    from vt_dynamics.fleet.summary import _force_stats, default_limits
    stamps, chainage, z = joint_run()
    forces = StreamingEngine(PARAMS, contact='hertz').push(stamps, chainage, z).forces_n
    q0 = PARAMS.static_wheel_load_n
    stats = _force_stats(q0, [forces[:, j] for j in range(4)], default_limits())
    assert stats['min_total_force_n'] == 0.0
    assert stats['unloaded_samples'] == int(np.count_nonzero(q0 + forces == 0.0)) > 0
