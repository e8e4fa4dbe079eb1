"""
The study's P2 case: a dipped joint through the engine, the Radau reference and Jenkins.

Rendered into ``comparison.md`` of ``vt-dynamics study`` and into docs/validation.md. One Radau
run on a 20 kHz grid gives both the reference at the engine's 1 kHz output instants (every 20th
point) and the continuous force (its P1 peak and the P2 between the output instants).
"""

from dataclasses import dataclass

import numpy as np

from vt_dynamics.contract import NANOSECONDS_PER_SECOND

from vt_dynamics.studies.isolated_defect import (compare_p2, defect_case, defect_window,
                                                 jenkins_p2_n, jenkins_track_per_wheel,
                                                 JOINT_ALPHA_RAD, JOINT_HALF_LENGTH_M,
                                                 P2_CUTOFF_HZ, p2_of, reference_forces)

#: Speed of the P2 case [km/h] (the study's reference speed, the source's default).
P2_SPEED_KMH = 250.0
#: Output rate of the engine in the P2 case [Hz] (the node's default).
P2_OUTPUT_RATE_HZ = 1000.0
#: Points of the fine reference grid per output step (20 kHz).
FINE_POINTS_PER_STEP = 20


@dataclass(frozen=True)
class P2Case:
    """Figures of the P2 case, per wheel, dynamic parts [N] unless named otherwise."""

    label: str
    speed_kmh: float
    substeps: int
    model_p2_n: float
    model_p2_single_step_n: float
    reference_p2_n: float
    reference_p2_continuous_n: float
    reference_peak_continuous_n: float
    model_peak_n: float
    reference_peak_n: float
    largest_raw_deviation_n: float
    jenkins_p2_n: float
    static_load_n: float
    track: dict

    @property
    def error(self):
        """Return the model P2 (default substeps) against the reference, same instants."""
        return self.model_p2_n / self.reference_p2_n - 1.0

    @property
    def error_single_step(self):
        """Return the same error with one model step per output step."""
        return self.model_p2_single_step_n / self.reference_p2_n - 1.0


def p2_case(params, substeps=None):
    """Compute the dipped joint at 250 km/h: engine (default and 1 substep), reference, Jenkins."""
    from vt_dynamics.engine import DEFAULT_SUBSTEPS  # the engine is the package's hub
    substeps = DEFAULT_SUBSTEPS if substeps is None else int(substeps)
    speed = P2_SPEED_KMH / 3.6
    profile, kinks, label = defect_case('joint')
    period_ns = int(round(NANOSECONDS_PER_SECOND / P2_OUTPUT_RATE_HZ))
    fine_ns = period_ns // FINE_POINTS_PER_STEP
    # The window of the engine's outputs (stamps k * period from the first sample at 0).
    steps = np.arange(0, int(0.6 * NANOSECONDS_PER_SECOND) // period_ns)
    coarse = steps[defect_window(steps * period_ns, speed)]
    fine_stamps = np.arange(coarse[0] * FINE_POINTS_PER_STEP,
                            coarse[-1] * FINE_POINTS_PER_STEP + 1) * fine_ns
    fine = reference_forces(params, fine_stamps / NANOSECONDS_PER_SECOND, profile, speed, 0.0,
                            kinks)
    at_outputs = fine[::FINE_POINTS_PER_STEP]
    model = compare_p2(params, 'joint', speed, substeps, P2_OUTPUT_RATE_HZ,
                       reference=at_outputs)
    if not np.array_equal(model['stamps_ns'], coarse * period_ns):
        raise RuntimeError('the engine output instants are not the expected 1 kHz grid')
    single = compare_p2(params, 'joint', speed, 1, P2_OUTPUT_RATE_HZ, reference=at_outputs)
    return P2Case(
        label=label, speed_kmh=P2_SPEED_KMH, substeps=substeps,
        model_p2_n=model['model_p2_n'], model_p2_single_step_n=single['model_p2_n'],
        reference_p2_n=model['reference_p2_n'],
        reference_p2_continuous_n=p2_of(fine, P2_OUTPUT_RATE_HZ * FINE_POINTS_PER_STEP),
        reference_peak_continuous_n=float(np.max(fine[:, 0])),
        model_peak_n=float(np.max(model['model_n'][:, 0])),
        reference_peak_n=float(np.max(at_outputs[:, 0])),
        largest_raw_deviation_n=float(np.max(np.abs(model['model_n'][:, 0]
                                                    - at_outputs[:, 0]))),
        jenkins_p2_n=jenkins_p2_n(params, JOINT_ALPHA_RAD, speed)[1],
        static_load_n=float(params.static_wheel_load_n), track=jenkins_track_per_wheel(params))


def p2_markdown(case):
    """Return the Markdown section of the P2 case (a level-2 heading and its text)."""
    return '\n'.join(['## Isolated defect: the P2 force of a dipped joint', '']
                     + _p2_method(case) + _p2_table(case) + _p2_jenkins(case)
                     + _p2_resolution(case) + [''])


def _p2_method(case):
    """Return the paragraph on how P2 is computed, and a blank line."""
    kn = 1e-3
    return [
        f"A {case.label} at {case.speed_kmh:g} km/h, run through the engine's live path "
        "(one sample per call, as the node) at the node's default output of "
        f'{P2_OUTPUT_RATE_HZ:g} Hz with {case.substeps} substeps, profile sampled every '
        "0.01 m. P2 is the leading wheel's peak dynamic force after a "
        f'{P2_CUTOFF_HZ:g} Hz low-pass (4th-order Butterworth, zero phase: '
        '`scipy.signal.sosfiltfilt`); the reference is a Radau integration (rtol 1e-8) of the '
        'same continuous model with the exact V under each wheel, sampled at the same '
        'instants and filtered the same way. Dynamic parts (P0 = '
        f'{case.static_load_n * kn:.1f} kN excluded); the model is linear, so P2 - P0 scales '
        'with 2 alpha.',
        '',
    ]


def _p2_table(case):
    """Return the table of P2 by method, and a blank line."""
    kn = 1e-3
    return [
        '| Quantity | Value | Against the reference |',
        '|---|---|---|',
        f'| Radau reference at the output instants [kN] | {case.reference_p2_n * kn:.2f} | |',
        f'| Model, {case.substeps} substeps (default) [kN] | {case.model_p2_n * kn:.2f} | '
        f'{100 * case.error:+.2f} % |',
        f'| Model, 1 substep (Tustin at the output rate) [kN] | '
        f'{case.model_p2_single_step_n * kn:.2f} | {100 * case.error_single_step:+.2f} % |',
        f'| Radau, continuous (20 kHz), P2 [kN] | {case.reference_p2_continuous_n * kn:.2f} | '
        f'{100 * (case.reference_p2_continuous_n / case.reference_p2_n - 1):+.2f} % |',
        f"| Jenkins et al. (1974) with the model's track [kN] | {case.jenkins_p2_n * kn:.2f} | "
        f'{100 * (case.jenkins_p2_n / case.reference_p2_n - 1):+.2f} % |',
        f'| Radau, continuous, unfiltered peak (P1 region) [kN] | '
        f'{case.reference_peak_continuous_n * kn:.1f} | |',
        f'| Radau at the output instants, unfiltered peak [kN] | '
        f'{case.reference_peak_n * kn:.1f} | |',
        f'| Model output, unfiltered peak [kN] | {case.model_peak_n * kn:.1f} | '
        f'largest deviation {case.largest_raw_deviation_n * kn:.1f} kN |',
        '',
    ]


def _p2_jenkins(case):
    """Return the comparison with the Jenkins formula, and a blank line."""
    track = case.track
    jenkins_gap = case.model_p2_n / case.jenkins_p2_n - 1.0
    continuous_gap = case.reference_p2_continuous_n / case.jenkins_p2_n - 1.0
    return [
        'Jenkins: P2 = P0 + 2 alpha V sqrt(Mu/(Mu+Mt)) [1 - pi Ct / (4 sqrt(Kt (Mu+Mt)))] '
        f"sqrt(Kt Mu) with the model's own per-wheel values: Mu = m_w / 2 = "
        f'{track["unsprung_mass_kg"]:g} kg, Mt = m_r / 2 = {track["track_mass_kg"]:g} kg, '
        f'Kt = 2k_zr / 2 = {track["track_stiffness_n_per_m"] * 1e-6:g} MN/m, Ct = 2c_zr / 2 = '
        f'{track["track_damping_ns_per_m"] * 1e-3:g} kN s/m (the track of the model is one mass '
        'per axle on its foundation, carrying both wheels: half of each per wheel), alpha = '
        f'{JOINT_ALPHA_RAD * 1e3:g} mrad.',
        '',
        f'The model at its output instants is {100 * jenkins_gap:+.1f} % from Jenkins, its '
        f'continuous P2 (the Radau row) {100 * continuous_gap:+.1f} %. The formula is the '
        'response of one unsprung mass on a single-degree-of-freedom track to one slope '
        'change 2 alpha, with the contact rigid; the model differs in what the formula leaves '
        'out: the contact spring k_H in series (18 times Kt: it lowers the coupled mode a '
        'little), the primary suspension and the bogie above the wheelset, the other wheelset '
        'of the bogie (2a_b behind, on its own track mass), and the entry and exit kinks of '
        f'the V (slope changes of alpha {JOINT_HALF_LENGTH_M:g} m before and after the joint, '
        'whose responses overlap that of the joint at this speed). Nothing is tuned towards '
        'the formula.',
        '',
    ]


def _p2_resolution(case):
    """Return what the output rate cannot resolve (P1)."""
    return [
        'What the output rate cannot resolve: the P1 force, the contact peak within a '
        'millisecond of the joint, rings in the track-on-contact mode near 700 Hz, above the '
        f'Nyquist frequency of the {P2_OUTPUT_RATE_HZ:g} Hz output (500 Hz). The published '
        "samples catch it at arbitrary phases (the reference's own samples at the output "
        'instants miss its continuous peak by the amount in the table), and with '
        f'{case.substeps} substeps the model does not follow it either: the unfiltered '
        'samples near the joint deviate from the reference by the largest deviation shown, '
        'while their low-passed P2 agrees. P1 cannot be read from the topics; only P2 (below '
        f'{P2_CUTOFF_HZ:g} Hz) is a result of the model at its output rate. Even P2 is read '
        'at the output instants: its continuous peak between them is higher by the amount '
        'shown, a sampling effect common to the model and the reference.',
    ]


def p2_csv_rows(case):
    """Return (header, rows) of the P2 case for ``p2_dipped_joint.csv``."""
    header = ['quantity', 'value_n']
    rows = [['reference_p2_at_outputs', case.reference_p2_n],
            [f'model_p2_substeps_{case.substeps}', case.model_p2_n],
            ['model_p2_substeps_1', case.model_p2_single_step_n],
            ['reference_p2_continuous', case.reference_p2_continuous_n],
            ['jenkins_p2', case.jenkins_p2_n],
            ['reference_peak_continuous', case.reference_peak_continuous_n],
            ['model_peak_at_outputs', case.model_peak_n],
            ['static_wheel_load', case.static_load_n]]
    return header, rows
