"""
Predicted carbody accelerations and ride comfort at one speed: :func:`comfort_table`.

The model's vertical carbody acceleration above the front bogie pivot, at the centre and above
the rear pivot (rigid modes and the bending modes), from the same ORE integral as sigma_Q:
the RMS, the Wb-weighted RMS a_wz (EN 12299 / ISO 8041 weighting), the Sperling index Wz and
their comfort scales. :func:`rigid_carbody` makes the same carbody rigid (bending stiffness
x :data:`RIGID_STIFFNESS_FACTOR`: the first bending mode moves from 8 Hz to 800 Hz), so the
effect of the flexible carbody is measured, not assumed (``vt-dynamics comfort
--compare-rigid``).
"""

from vt_dynamics.analysis.comfort import (sperling_comfort, sperling_index_from_psd,
                                          weighted_rms_from_psd)
from vt_dynamics.model.carbody_response import (carbody_acceleration_rms, CARBODY_POINTS,
                                                predicted_acceleration_spectrum)

#: Factor on the bending stiffness that makes the carbody rigid in the comfort band.
RIGID_STIFFNESS_FACTOR = 1e4


def comfort_table(params, speed_mps, track):
    """Return rows (point, rms, a_wz, Wz, comfort) [m/s^2] of the predicted accelerations."""
    frequency_hz, psd = predicted_acceleration_spectrum(params, speed_mps, track)
    rms = carbody_acceleration_rms(params, speed_mps, track)
    weighted = weighted_rms_from_psd(frequency_hz, psd)
    rows = []
    for index, point in enumerate(CARBODY_POINTS):
        wz = float(sperling_index_from_psd(frequency_hz, psd[:, index]))
        rows.append((point, float(rms[index]), float(weighted[index]), wz, sperling_comfort(wz)))
    return rows


def rigid_carbody(params):
    """Return ``params`` with the carbody made rigid in the comfort band."""
    return params.replace(carbody_bending_stiffness_nm2=(
        params.carbody_bending_stiffness_nm2 * RIGID_STIFFNESS_FACTOR))
