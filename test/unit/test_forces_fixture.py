"""
The published forces of a fixed input equal those stored, to round-off (1e-6 N).

``fixtures/forces_fixture.npz`` was written by ``fixtures/make_forces_fixture.py`` at commit
e6453b9, before the architecture moved (runtime layer, contract, split engine), and
regenerated since only where the model was meant to change. The live path
(the node's own per-sample call, which ``test_lossless`` shows equal to the live node over DDS)
and the batch path must give the same stamps and forces.

Not bit for bit: the BLAS kernels numpy picks depend on the CPU, and the same code gave forces
4.7e-9 N away from the stored ones on another machine of the same kind. 1e-6 N is still a
millionth of a newton on forces of kN: any change to the model or the profile shows. Bit-for-bit
equality of the node, ``process`` and the bags is held on one machine by test_lossless,
test_bag_roundtrip and test_offline. The fixture was regenerated when substeps (default 5)
and the acceleration outputs came in (the forces moved by -0.13 to -0.22 % in RMS).
"""

import hashlib
from pathlib import Path
import sys

import numpy as np

from vt_dynamics.io.processing import compute_forces
from vt_dynamics.model.parameters import VehicleTrackParameters

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / 'fixtures'))
from make_forces_fixture import fixed_input, FIXTURE, published_digest  # noqa: E402, I100

STORED = np.load(FIXTURE)
#: Round-off allowed between machines [N] (see the module docstring).
FORCE_TOLERANCE_N = 1e-6


def test_fixture_input_is_the_stored_one():
    stamps, chainage, z_up = fixed_input()
    np.testing.assert_array_equal(stamps, STORED['stamps_ns'])
    np.testing.assert_array_equal(chainage, STORED['chainage_m'])
    np.testing.assert_array_equal(z_up, STORED['z_up_m'])


def test_live_path_forces_as_stored():
    stamps, forces, engine = compute_forces(STORED['stamps_ns'], STORED['chainage_m'],
                                            STORED['z_up_m'], VehicleTrackParameters())
    assert engine.counts['non_finite'] == 1 and engine.counts['gap'] == 1
    np.testing.assert_array_equal(stamps, STORED['live_stamps_ns'])
    np.testing.assert_allclose(forces, STORED['live_forces_n'], rtol=0, atol=FORCE_TOLERANCE_N)


def test_the_former_batch_path_forces_as_stored_agree_too():
    stamps, forces, _ = compute_forces(STORED['stamps_ns'], STORED['chainage_m'],
                                       STORED['z_up_m'], VehicleTrackParameters())
    np.testing.assert_array_equal(stamps, STORED['batch_stamps_ns'])
    np.testing.assert_allclose(forces, STORED['batch_forces_n'], rtol=0, atol=FORCE_TOLERANCE_N)


def test_node_encoders_give_the_stored_message_bytes():
    # No BLAS here: the bytes the node would publish for the stored forces are fixed exactly.
    assert published_digest(STORED['live_stamps_ns'], STORED['live_forces_n']) == str(
        STORED['live_digest'])


def test_digest_sees_a_one_ulp_change():
    forces = STORED['live_forces_n'].copy()
    forces[1000, 2] = np.nextafter(forces[1000, 2], np.inf)
    assert published_digest(STORED['live_stamps_ns'], forces) != str(STORED['live_digest'])
    assert hashlib.sha256(b'').hexdigest() != str(STORED['live_digest'])
