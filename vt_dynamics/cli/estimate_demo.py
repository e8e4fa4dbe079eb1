"""
``vt-dynamics demo --estimate``: the live track estimator against the truth, with a report.

The forward model makes the sensors' accelerations (``simulate-sensors``: the streaming
engine over the ORE profile the irregularity source would publish for the same track, seed
and speed, plus white noise and a bias); ``vt-dynamics replay`` publishes them live at the
requested pace into a ``track_estimator`` process; a recorder takes its outputs. The report
``estimate_report.png`` shows the smoothed profile against the truth with the +/- 2 sigma
band the estimator states, the D1 (3-25 m) profiles, and the wheel force of axle 1 against
the forward engine's; ``estimate_summary.json`` holds the figures.

Not here (said in the documentation): the forward model runs in the ``simulate-sensors``
step, not as the ``dynamics_node`` process (that node publishes no axle-box or bogie
accelerations), and the Foxglove layout has no estimate panel.
"""

import json
import os
import time

import numpy as np

from vt_dynamics import contract
from vt_dynamics.cli.main import CliError
from vt_dynamics.files import atomic_write

REPORT_NAME = 'estimate_report.png'
SUMMARY_NAME = 'estimate_summary.json'
#: The node publishes its per-axle topics every this many samples (the recorder keeps up).
DEMO_DECIMATION = 10
#: Noise and bias of the demo's sensors [m/s^2].
DEMO_NOISE_MPS2, DEMO_BIAS_MPS2 = 0.02, 0.05


def _recorded(path):
    """Return {topic: (stamps, x, z)} of the recorded PointStamped / WrenchStamped topics."""
    from vt_dynamics.io.bags import iter_raw_messages
    from vt_dynamics.io.cdr import decode_point_stamped, decode_wrench_force_z
    found = {}
    for topic, msgtype, _, data in iter_raw_messages(path):
        if msgtype == contract.FORCE_TYPE:
            stamp, value = decode_wrench_force_z(data)
            x = np.nan
        else:
            stamp, x, _, value = decode_point_stamped(data)
        found.setdefault(topic, []).append((stamp, x, value))
    return {topic: np.array(rows) for topic, rows in found.items()}


def _start_chain(env, out_dir, sensor_bag, time_scale, start_m):
    from vt_dynamics.ros.processes import NodeProcess

    def log(name):
        return os.path.join(out_dir, 'logs', f'{name}.log')
    estimator = NodeProcess('track_estimator', env=env, log_path=log('track_estimator'),
                            params={'publish_decimation': DEMO_DECIMATION,
                                    'noise_mps2': DEMO_NOISE_MPS2,
                                    'input_history': 'keep_all',
                                    'start_chainage_m': start_m}).start()
    topics = [contract.absolute(t) for t in (
        contract.ESTIMATE_IRREGULARITY_TOPIC, contract.ESTIMATE_IRREGULARITY_STD_TOPIC,
        contract.ESTIMATE_FORCE_TOPICS[0], contract.ESTIMATE_FORCE_STD_TOPICS[0])]
    recorder = NodeProcess('vt-dynamics', ['record', os.path.join(out_dir, 'estimate_bag'),
                                           '--topics', *topics],
                           env=env, log_path=log('record')).start()
    inputs = [contract.absolute(t) for t in contract.SENSOR_TOPICS + (contract.SPEED_TOPIC,)]
    replay = NodeProcess('vt-dynamics', ['replay', str(sensor_bag), '--topics', *inputs,
                                         '--rate', f'{time_scale:g}', '--flow-control',
                                         '--wait-subscribers', '1'],
                         env=env, log_path=log('replay'))
    return estimator, recorder, replay


def run_estimate_demo(args, duration_s, speed_kmh, time_scale, env):
    """Run the estimator chain live and write the report; returns 0."""
    from vt_dynamics.estimation.sensors import ALL_SENSORS
    from vt_dynamics.io.sensor_bags import write_sensor_bag
    from vt_dynamics.model.parameters import VehicleTrackParameters
    out_dir = args.out
    speed = speed_kmh / 3.6
    params = VehicleTrackParameters()
    sensor_bag = os.path.join(out_dir, 'sensor_bag')
    length = speed * (duration_s + 10.0) + 50.0
    print(f'demo --estimate: simulating {length:.0f} m of sensors at {speed_kmh:g} km/h',
          flush=True)
    truth = write_sensor_bag(sensor_bag, params, (speed, length, 0, ALL_SENSORS),
                             (DEMO_NOISE_MPS2, DEMO_BIAS_MPS2), overwrite=True)
    estimate_bag = os.path.join(out_dir, 'estimate_bag')
    if os.path.exists(estimate_bag):
        import shutil
        shutil.rmtree(estimate_bag)
    # The odometer starts where the forward engine's first output puts the leading axle (in
    # service: a chainage reference, e.g. from a balise or GNSS).
    estimator, recorder, replay = _start_chain(env, out_dir, sensor_bag, time_scale,
                                               float(truth.front_chainage_m[0]))
    try:
        time.sleep(3.0)  # the recorder subscribes once it sees the estimator's publishers
        replay.start()
        code = replay.wait(timeout_s=duration_s / time_scale * 3.0 + 120.0)
        if code != 0:
            raise CliError(f'replay failed (exit {code}); logs in {out_dir}/logs')
        time.sleep(2.0)
    finally:
        recorder.stop()
        estimator.stop()
    recorded = _recorded(estimate_bag)
    summary = write_report(out_dir, recorded, truth, params, speed_kmh)
    print(f'report: {os.path.join(out_dir, REPORT_NAME)}\nsummary: '
          f'{os.path.join(out_dir, SUMMARY_NAME)}\n'
          + json.dumps(summary, indent=1), flush=True)
    return 0


def write_report(out_dir, recorded, truth, params, speed_kmh):
    """Draw the PNG (profile, D1 profile, force of axle 1 with +/- 2 sigma); the summary."""
    import matplotlib
    matplotlib.use('Agg')
    from matplotlib import pyplot as plt
    from scipy import signal
    from vt_dynamics.analysis.track_quality import d1_filter_taps
    profile = recorded.get(contract.absolute(contract.ESTIMATE_IRREGULARITY_TOPIC))
    profile_std = recorded.get(contract.absolute(contract.ESTIMATE_IRREGULARITY_STD_TOPIC))
    force = recorded.get(contract.absolute(contract.ESTIMATE_FORCE_TOPICS[0]))
    force_std = recorded.get(contract.absolute(contract.ESTIMATE_FORCE_STD_TOPICS[0]))
    if profile is None or force is None or len(profile) < 100:
        raise CliError('the estimator published too little to report; see the logs')
    x, z, s = profile[:, 1], profile[:, 2], profile_std[:len(profile), 2]
    true_z = truth.profile.evaluate(x)
    figure, axes = plt.subplots(3, 1, figsize=(11, 10))
    axes[0].fill_between(x, (z - 2 * s) * 1e3, (z + 2 * s) * 1e3, color='C0', alpha=0.25,
                         label='estimate +/- 2 sigma (stated)')
    axes[0].plot(x, true_z * 1e3, 'k', lw=0.8, label='truth')
    axes[0].plot(x, z * 1e3, 'C0', lw=0.8, label='estimate (smoothed)')
    axes[0].set(xlabel='chainage [m]', ylabel='irregularity z [mm, up]',
                title=f'track estimator at {speed_kmh:g} km/h, 9 sensors, noise '
                      f'{DEMO_NOISE_MPS2} m/s^2, bias {DEMO_BIAS_MPS2} m/s^2')
    taps = d1_filter_taps(float(np.median(np.diff(x))))
    keep = slice(taps.size // 2, len(x) - taps.size // 2)
    d1_true = signal.oaconvolve(true_z, taps, mode='valid')
    d1_est = signal.oaconvolve(z, taps, mode='valid')
    correlation = float(np.corrcoef(d1_est, d1_true)[0, 1]) if d1_true.size > 10 else np.nan
    axes[1].plot(x[keep], d1_true * 1e3, 'k', lw=0.8, label='truth, D1 (3-25 m)')
    axes[1].plot(x[keep], d1_est * 1e3, 'C0', lw=0.8,
                 label=f'estimate, D1 (corr {correlation:.3f})')
    axes[1].set(xlabel='chainage [m]', ylabel='D1 longitudinal level [mm]')
    t0 = truth.stamps_ns[0]
    t = (force[:, 0] - t0) / contract.NANOSECONDS_PER_SECOND
    index = np.searchsorted(truth.stamps_ns, force[:, 0].astype(np.int64))
    f_true = truth.forces_n[np.minimum(index, len(truth.forces_n) - 1), 0]
    fs = force_std[:len(force), 2]
    axes[2].fill_between(t, force[:, 2] - 2 * fs, force[:, 2] + 2 * fs, color='C1', alpha=0.3,
                         label='estimate +/- 2 sigma')
    axes[2].plot(t, f_true, 'k', lw=0.6, label='forward engine')
    axes[2].plot(t, force[:, 2], 'C1', lw=0.6, label='estimate')
    axes[2].set(xlabel='time [s]', ylabel='Delta Q axle 1 [N]')
    for axis in axes:
        axis.legend(loc='upper right', fontsize=8)
        axis.grid(alpha=0.3)
    figure.tight_layout()
    path = os.path.join(out_dir, REPORT_NAME)
    import io
    buffer = io.BytesIO()
    figure.savefig(buffer, format='png', dpi=90)
    plt.close(figure)
    atomic_write(path, buffer.getvalue())
    inside = float(np.mean(np.abs(z - true_z) <= 2 * s))
    summary = {'speed_kmh': speed_kmh, 'profile_nodes': int(len(x)),
               'profile_error_rms_mm': float(np.std(z - true_z) * 1e3),
               'profile_stated_sigma_mean_mm': float(np.mean(s) * 1e3),
               'profile_within_2_sigma': inside, 'd1_correlation': correlation,
               'force_axle_1_rms_true_n': float(np.std(f_true)),
               'force_axle_1_rms_estimate_n': float(np.std(force[:, 2]))}
    atomic_write(os.path.join(out_dir, SUMMARY_NAME), json.dumps(summary, indent=1) + '\n')
    return summary
