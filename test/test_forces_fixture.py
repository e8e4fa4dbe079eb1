"""
The published forces of a fixed input equal, bit for bit, those stored before the redesign.

``fixtures/forces_fixture.npz`` was written by ``fixtures/make_forces_fixture.py`` at commit
e6453b9, before the architecture moved (runtime layer, contract, split engine). The live path
(the node's own per-sample call, which ``test_lossless`` shows equal to the live node over DDS)
and the batch path must give the same stamps and forces, and the node's encoders the same
message bytes.
"""

import hashlib
from pathlib import Path
import sys

import numpy as np

from vt_dynamics.io.processing import compute_forces
from vt_dynamics.model.parameters import VehicleTrackParameters

sys.path.insert(0, str(Path(__file__).resolve().parent / 'fixtures'))
from make_forces_fixture import fixed_input, FIXTURE, published_digest  # noqa: E402, I100

STORED = np.load(FIXTURE)


def test_fixture_input_is_the_stored_one():
    stamps, chainage, z_up = fixed_input()
    np.testing.assert_array_equal(stamps, STORED['stamps_ns'])
    np.testing.assert_array_equal(chainage, STORED['chainage_m'])
    np.testing.assert_array_equal(z_up, STORED['z_up_m'])


def test_live_path_forces_bit_for_bit():
    stamps, forces, engine = compute_forces(STORED['stamps_ns'], STORED['chainage_m'],
                                            STORED['z_up_m'], VehicleTrackParameters())
    assert engine.counts['non_finite'] == 1 and engine.counts['gap'] == 1
    np.testing.assert_array_equal(stamps, STORED['live_stamps_ns'])
    assert forces.tobytes() == STORED['live_forces_n'].tobytes()
    assert published_digest(stamps, forces) == str(STORED['live_digest'])


def test_batch_path_forces_bit_for_bit():
    stamps, forces, _ = compute_forces(STORED['stamps_ns'], STORED['chainage_m'],
                                       STORED['z_up_m'], VehicleTrackParameters(), batch=True)
    np.testing.assert_array_equal(stamps, STORED['batch_stamps_ns'])
    assert forces.tobytes() == STORED['batch_forces_n'].tobytes()


def test_digest_sees_a_one_ulp_change():
    forces = STORED['live_forces_n'].copy()
    forces[1000, 2] = np.nextafter(forces[1000, 2], np.inf)
    assert published_digest(STORED['live_stamps_ns'], forces) != str(STORED['live_digest'])
    assert hashlib.sha256(b'').hexdigest() != str(STORED['live_digest'])
