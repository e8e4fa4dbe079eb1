"""
``vt-dynamics demo --estimate``: the live track estimator against the truth, with a report.

The forward model makes the sensors' accelerations (``simulate-sensors``: the streaming
engine over the ORE profile the irregularity source would publish for the same track, seed
and speed, plus white noise and a bias); ``vt-dynamics replay`` publishes them live at the
requested pace into a ``track_estimator`` process; a recorder takes its outputs. The report
and the summary are :func:`vt_dynamics.estimation.demo_report.write_estimate_report`.

Not here (said in the documentation): the forward model runs in the ``simulate-sensors``
step, not as the ``dynamics_node`` process (that node publishes no axle-box or bogie
accelerations), and the Foxglove layout has no estimate panel.
"""

from dataclasses import dataclass
import os
import shutil
import time

from vt_dynamics import contract
from vt_dynamics.estimation.demo_report import REPORT_NAME, SUMMARY_NAME, write_estimate_report
from vt_dynamics.io.estimate_bags import read_estimates
from vt_dynamics.io.sensor_bags import write_sensor_bag
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.ros.demo_run import DemoError
from vt_dynamics.ros.processes import NodeProcess

#: The node publishes its per-axle topics every this many samples (the recorder keeps up).
DEMO_DECIMATION = 10
#: Noise and bias of the demo's sensors [m/s^2].
DEMO_NOISE_MPS2, DEMO_BIAS_MPS2 = 0.02, 0.05


@dataclass(frozen=True)
class EstimateDemoResult:
    """What the run wrote: the report, the summary file and its figures."""

    png_path: str
    summary_path: str
    summary: dict


def _start_chain(env, out_dir, sensor_bag, time_scale, start_m):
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


def run_estimate_demo(settings, env, say):
    """
    Run the estimator chain live and write the report.

    Parameters
    ----------
    settings : vt_dynamics.ros.demo_run.DemoSettings
        Its duration, speed, time scale and output folder are used.
    env : dict
        Environment of the processes (their ROS domain).
    say : callable
        Called with each progress line.

    Returns
    -------
    EstimateDemoResult

    Raises
    ------
    DemoError
        The replay failed.
    ValueError
        The estimator published too little to report.

    """
    out_dir = settings.out_dir
    speed = settings.speed_kmh / 3.6
    sensor_bag = os.path.join(out_dir, 'sensor_bag')
    length = speed * (settings.duration_s + 10.0) + 50.0
    say(f'demo --estimate: simulating {length:.0f} m of sensors at {settings.speed_kmh:g} km/h')
    truth = write_sensor_bag(sensor_bag, VehicleTrackParameters(),
                             (speed, length, 0, contract.SENSOR_NAMES),
                             (DEMO_NOISE_MPS2, DEMO_BIAS_MPS2), overwrite=True)
    estimate_bag = os.path.join(out_dir, 'estimate_bag')
    if os.path.exists(estimate_bag):
        shutil.rmtree(estimate_bag)
    # The odometer starts where the forward engine's first output puts the leading axle (in
    # service: a chainage reference, e.g. from a balise or GNSS).
    estimator, recorder, replay = _start_chain(env, out_dir, sensor_bag, settings.time_scale,
                                               float(truth.front_chainage_m[0]))
    try:
        time.sleep(3.0)  # the recorder subscribes once it sees the estimator's publishers
        replay.start()
        code = replay.wait(timeout_s=settings.duration_s / settings.time_scale * 3.0 + 120.0)
        if code != 0:
            raise DemoError(f'replay failed (exit {code}); logs in {out_dir}/logs')
        time.sleep(2.0)
    finally:
        recorder.stop()
        estimator.stop()
    summary = write_estimate_report(out_dir, read_estimates(estimate_bag), truth,
                                    settings.speed_kmh, (DEMO_NOISE_MPS2, DEMO_BIAS_MPS2))
    return EstimateDemoResult(os.path.join(out_dir, REPORT_NAME),
                              os.path.join(out_dir, SUMMARY_NAME), summary)
