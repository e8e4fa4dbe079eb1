"""
The live dynamics node over DDS: a thin, deterministic adapter around the streaming engine.

The node runs as a separate process; an in-test probe publishes irregularity samples with fixed
stamps and collects the four force topics. Every comparison is against the in-process
:class:`StreamingEngine` fed the same samples one by one (as the node is), so any processing
of the node's own would show. Samples go out in chunks, each followed by a wait for the
outputs the reference says it produces: flow control, so no queue can overflow, and the point
in the stream where a service call or parameter change lands is known exactly.
"""

from pathlib import Path
import signal

from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus
from geometry_msgs.msg import PointStamped, WrenchStamped
import numpy as np
import pytest
from rcl_interfaces.msg import Parameter as ParameterMsg, ParameterType, ParameterValue
from rcl_interfaces.srv import GetParameters, SetParameters
from rclpy.qos import QoSProfile, ReliabilityPolicy
from std_srvs.srv import Trigger
from trajectory_msgs.msg import JointTrajectory

from vt_dynamics import contract
from vt_dynamics.engine import InputLimits, REJECTION_KINDS, StreamingEngine
from vt_dynamics.io.cdr import decode_force_batch
from vt_dynamics.model.irregularity import SpeedSchedule, synthesise_ore_profile
from vt_dynamics.model.parameters import VehicleTrackParameters
from vt_dynamics.nodes.ros_parameters import DEFAULT_DAMPING_RATIOS
from vt_dynamics.ros.background import InProcessNode
from vt_dynamics.ros.domain import isolated_ros_env
from vt_dynamics.ros.processes import NodeProcess


CONFIG_DIR = Path(__file__).resolve().parents[2] / 'config'
ORIGIN_NS = 1_000_000_000_000
PERIOD_NS = 1_000_000
SPEED_MPS = 250.0 / 3.6
AXLE_TOPICS = list(contract.BAG_FORCE_TOPICS)
#: Flow control: wait for the outputs once this many are outstanding per axle (or this many
#: samples were sent), below the default depth of 1000 of every queue in between.
CHUNK_OUTPUTS = 600
CHUNK_SAMPLES = 200


def table1():
    """Return the parameter set the node builds from its defaults (Table 1's ratios)."""
    return VehicleTrackParameters.from_dict(dict(DEFAULT_DAMPING_RATIOS))


def ore_samples(n_samples, speed_mps=SPEED_MPS, spacing_m=0.25, seed=3, schedule=None):
    """Return (stamps_ns int64, chainage_m, z_up_m) of an ORE low profile, shape (n,) each."""
    length_m = n_samples * spacing_m
    chainage, z_up = synthesise_ore_profile(max(length_m, 200.0), seed=seed).sample_uniform(
        spacing_m, length_m)
    if schedule is None:
        schedule = SpeedSchedule(speed_mps)
    stamps = ORIGIN_NS + np.round(schedule.time_at(chainage) * 1e9).astype(np.int64)
    return stamps, chainage, z_up


class Reference:
    """The in-process engine fed sample by sample, recording each push's outputs."""

    def __init__(self, params=None):
        self.engine = StreamingEngine(params or table1(), limits=InputLimits())
        self.stamps, self.forces = [], []

    def push(self, stamp_ns, chainage_m, z_up_m):
        output = self.engine.push([stamp_ns], [chainage_m], [z_up_m])
        self.stamps.extend(output.stamps_ns.tolist())
        self.forces.extend(output.forces_n.tolist())

    @property
    def count(self):
        return len(self.stamps)

    def arrays(self):
        return np.array(self.stamps, dtype=np.int64), np.array(self.forces).reshape(-1, 4)


class Link(InProcessNode):
    """
    Probe side of a running node: input publisher, force collectors, service clients.

    Spun in the test's own thread (``spin_thread=False``), in :meth:`wait_until`: the
    EventsExecutor needed for kHz force streams holds the GIL while it spins (rclpy 7.1.6),
    and a background spin thread would starve the test thread.
    """

    def __init__(self, domain_id, node_name='dynamics_node', batch=False):
        self.node_name = node_name
        # batch: take the forces from the one batch topic (a message per input sample) rather
        # than the four per-axle topics (four per output step): the tests of long runs, whose
        # subject is the forces and not the per-axle transport, then spend no minute in rclpy.
        self.batch = batch
        super().__init__(domain_id, 'vt_test_link', executor='events', spin_thread=False)
        assert self.wait_until(
            lambda: self.publisher.get_subscription_count() >= 1
            and all(s.get_publisher_count() >= 1 for s in self.subscriptions)
            and all(c.service_is_ready() for c in self.clients.values()),
            timeout_s=30.0), 'the node did not match the probe'

    def create_entities(self, node):
        qos = QoSProfile(depth=1000, reliability=ReliabilityPolicy.RELIABLE)
        self.publisher = node.create_publisher(PointStamped, contract.BAG_IRREGULARITY_TOPIC,
                                               qos)
        self.forces = [[] for _ in AXLE_TOPICS]
        self.last_messages = [None] * 4
        if self.batch:
            self.subscriptions = [node.create_subscription(
                JointTrajectory, contract.BAG_BATCH_TOPIC, self._on_batch, qos, raw=True)]
        else:
            self.subscriptions = [
                node.create_subscription(WrenchStamped, topic, self._collector(axle), qos)
                for axle, topic in enumerate(AXLE_TOPICS)]
        self.diagnostics = []
        node.create_subscription(DiagnosticArray, contract.DIAGNOSTICS_TOPIC,
                                 lambda m: self.diagnostics.append(m.status[0]), 100)
        base = f'/{self.node_name}'
        self.clients = {'reset': node.create_client(Trigger, f'{base}/reset'),
                        'set': node.create_client(SetParameters, f'{base}/set_parameters'),
                        'get': node.create_client(GetParameters, f'{base}/get_parameters')}
        self.message = PointStamped()
        self.message.header.frame_id = contract.TRACK_FRAME

    def _collector(self, axle):
        forces = self.forces[axle]

        def on_message(message):
            forces.append((contract.stamp_to_ns(message.header.stamp), message.wrench.force.z))
            self.last_messages[axle] = message
        return on_message

    def _on_batch(self, data):
        stamps, forces = decode_force_batch(data)
        for axle, collected in enumerate(self.forces):
            collected.extend((stamp, row[axle]) for stamp, row in zip(stamps, forces))

    def counts(self):
        return [len(axle) for axle in self.forces]

    def send(self, stamp_ns, chainage_m, z_up_m):
        message = self.message
        message.header.stamp.sec, message.header.stamp.nanosec = contract.ns_to_sec_nanosec(
            stamp_ns)
        message.point.x = float(chainage_m)
        message.point.z = float(z_up_m)
        self.publisher.publish(message)

    def wait_outputs(self, count, timeout_s=30.0):
        ok = self.wait_until(lambda: min(self.counts()) >= count, timeout_s)
        got = self.counts()
        assert ok, f'expected {count} outputs per axle, got {got}'
        assert all(n == count for n in got), f'expected {count} outputs per axle, got {got}'

    def feed(self, reference, stamps, chainage, z_up):
        """Send samples in chunks, pushing each into ``reference`` too, and wait for outputs."""
        waited_count, sent = reference.count, 0
        for i in range(len(stamps)):
            self.send(stamps[i], chainage[i], z_up[i])
            reference.push(stamps[i], chainage[i], z_up[i])
            sent += 1
            if reference.count - waited_count >= CHUNK_OUTPUTS or sent >= CHUNK_SAMPLES:
                self.wait_outputs(reference.count)
                waited_count, sent = reference.count, 0
        self.wait_outputs(reference.count)

    def received(self):
        """Return (stamps int64 shape (n,), forces [N] shape (n, 4)) of all four axles."""
        columns = [np.array(axle) for axle in self.forces]
        stamps = columns[0][:, 0].astype(np.int64) if columns[0].size else np.empty(0, int)
        for column in columns[1:]:
            np.testing.assert_array_equal(column[:, 0].astype(np.int64), stamps)
        for axle, message in enumerate(self.last_messages if not self.batch else (), start=1):
            assert message.header.frame_id == f'axle_{axle}'
            assert (message.wrench.force.x, message.wrench.force.y, message.wrench.torque.x,
                    message.wrench.torque.y, message.wrench.torque.z) == (0.0,) * 5
        # Stamps ~1e12 ns are exact in float64 (< 2**53).
        return stamps, np.column_stack([column[:, 1] for column in columns])

    def call(self, client, request, timeout_s=10.0):
        future = self.clients[client].call_async(request)
        assert self.wait_until(future.done, timeout_s), f'service {client} did not answer'
        return future.result()

    def set_double(self, name, value):
        request = SetParameters.Request()
        request.parameters = [ParameterMsg(name=name, value=ParameterValue(
            type=ParameterType.PARAMETER_DOUBLE, double_value=float(value)))]
        return self.call('set', request).results[0]

    def get_values(self, names):
        values = self.call('get', GetParameters.Request(names=list(names))).values
        result = {}
        for name, value in zip(names, values):
            result[name] = {ParameterType.PARAMETER_DOUBLE: value.double_value,
                            ParameterType.PARAMETER_INTEGER: value.integer_value,
                            ParameterType.PARAMETER_STRING: value.string_value,
                            ParameterType.PARAMETER_BOOL: value.bool_value}.get(value.type)
        return result


@pytest.fixture
def probe(ros_env):
    """Return a factory of a Link on the test's domain, closed after the test."""
    links = []

    def make(**kwargs):
        links.append(Link(int(ros_env['ROS_DOMAIN_ID']), **kwargs))
        return links[-1]

    yield make
    for link in links:
        link.close()


def start_dynamics_node(start_node, **params):
    node = start_node('dynamics_node', params=params or None)
    node.wait_for_log(r'ready: ', timeout_s=30.0)
    return node


def assert_on_grid(stamps, origin_ns):
    """Stamps are exactly origin + k * dt with consecutive k."""
    offsets = stamps - origin_ns
    assert np.all(offsets % PERIOD_NS == 0)
    assert np.all(np.diff(stamps) == PERIOD_NS)


def max_step_change(forces):
    """Largest step-to-step change of each axle's force [N], shape (4,)."""
    return np.abs(np.diff(forces, axis=0)).max(axis=0)


def test_deterministic_on_grid_equal_to_engine_and_reset(start_node, probe):
    node = start_dynamics_node(start_node)
    link = probe()
    stamps, chainage, z_up = ore_samples(1500)
    first = Reference()
    # Before the rear axle is covered (21.56 m = 86 samples) nothing is published.
    link.feed(first, stamps[:80], chainage[:80], z_up[:80])
    assert first.count == 0 and link.counts() == [0] * 4
    link.feed(first, stamps[80:], chainage[80:], z_up[80:])
    node_stamps, node_forces = link.received()
    ref_stamps, ref_forces = first.arrays()
    assert node_stamps.size == ref_stamps.size > 4000
    np.testing.assert_array_equal(node_stamps, ref_stamps)
    assert_on_grid(node_stamps, int(stamps[0]))
    np.testing.assert_allclose(node_forces, ref_forces, rtol=1e-9,
                               atol=1e-9 * np.abs(ref_forces).max())
    assert np.abs(node_forces).max() > 100.0

    response = link.call('reset', Trigger.Request())
    assert response.success and 'reset' in response.message
    assert 'engine reset' in node.log_text()
    n_first = node_stamps.size
    # The same input again: after the reset the node waits for coverage again, then
    # reproduces the first run bit for bit.
    second = Reference()
    for i in range(80):
        link.send(stamps[i], chainage[i], z_up[i])
    link.spin_for(0.5)
    assert link.counts() == [n_first] * 4
    for i in range(80):
        second.push(stamps[i], chainage[i], z_up[i])
    link.feed(Offset(second, n_first), stamps[80:], chainage[80:], z_up[80:])
    again_stamps, again_forces = link.received()
    np.testing.assert_array_equal(again_stamps[n_first:], node_stamps)
    np.testing.assert_array_equal(again_forces[n_first:], node_forces)


class Offset:
    """A Reference whose count includes outputs received before it started."""

    def __init__(self, reference, already):
        self.reference, self.already = reference, already

    def push(self, *sample):
        self.reference.push(*sample)

    @property
    def count(self):
        return self.reference.count + self.already


def test_speed_ramp_has_no_jump(start_node, probe):
    start_dynamics_node(start_node)
    link = probe(batch=True)
    # 150 -> 250 km/h over 2 km, after 100 m at constant speed; then 300 m at 250 km/h.
    ramp = SpeedSchedule([(100.0, 150.0 / 3.6), (2100.0, 250.0 / 3.6)])
    stamps, chainage, z_up = ore_samples(9600, schedule=ramp)
    reference = Reference()
    link.feed(reference, stamps, chainage, z_up)
    node_stamps, node_forces = link.received()
    ref_stamps, ref_forces = reference.arrays()
    np.testing.assert_array_equal(node_stamps, ref_stamps)
    assert_on_grid(node_stamps, int(stamps[0]))
    np.testing.assert_allclose(node_forces, ref_forces, rtol=1e-9,
                               atol=1e-9 * np.abs(ref_forces).max())
    # The constant-speed stretch at the end (250 km/h) sets the scale of step changes.
    time_s = (node_stamps - node_stamps[0]) / 1e9
    ramp_end_s = ramp.time_at(2100.0)
    during = max_step_change(node_forces[time_s < ramp_end_s])
    after = max_step_change(node_forces[time_s > ramp_end_s + 0.5])
    assert np.all(during <= 1.2 * after), (during, after)


def bad_input_sequence():
    """
    Return samples with one bad sample of every kind between good ones, and the kinds.

    Each bad sample is judged against the last accepted one; the good samples continue the
    profile (after a gap from the new position).
    """
    stamps, chainage, z_up = (list(a) for a in ore_samples(1400))
    stamps_out, chainage_out, z_out = [], [], []
    dt_ns = int(round(0.25 / SPEED_MPS * 1e9))
    shift_ns, shift_m = 0, 0.0
    bad_at = {300: 'nan', 320: 'inf', 340: 'backwards', 360: 'repeated', 380: 'stamp_back',
              400: 'zero_dt', 420: 'too_fast', 440: 'z_large', 600: 'gap_m', 900: 'gap_s'}
    for i in range(len(stamps)):
        kind = bad_at.get(i)
        t, x, z = stamps[i] + shift_ns, chainage[i] + shift_m, z_up[i]
        last_t, last_x = stamps_out[-1] if stamps_out else 0, chainage_out[-1] if \
            chainage_out else 0.0
        extra = None
        if kind == 'nan':
            extra = (t, x, float('nan'))
        elif kind == 'inf':
            extra = (t, float('inf'), z)
        elif kind == 'backwards':
            extra = (t, last_x - 1.0, z)
        elif kind == 'repeated':
            extra = (t, last_x, z)
        elif kind == 'stamp_back':
            extra = (last_t - dt_ns, x, z)
        elif kind == 'zero_dt':
            extra = (last_t, x, z)
        elif kind == 'too_fast':
            extra = (last_t + 1_000_000, x, z)
        elif kind == 'z_large':
            extra = (t, x, 0.2)
        elif kind == 'gap_m':
            shift_m += 10.0
            shift_ns += int(10.0 / SPEED_MPS * 1e9)
            t, x = stamps[i] + shift_ns, chainage[i] + shift_m
        elif kind == 'gap_s':
            shift_ns += 3_000_000_000
            t = stamps[i] + shift_ns
        if extra is not None:
            stamps_out.append(int(extra[0]))
            chainage_out.append(extra[1])
            z_out.append(extra[2])
        stamps_out.append(int(t))
        chainage_out.append(x)
        z_out.append(z)
    return stamps_out, chainage_out, z_out


def diagnostics_values(status):
    return {item.key: item.value for item in status.values}


def test_bad_input_counted_survived_and_equal_to_engine(start_node, probe):
    node = start_dynamics_node(start_node, diagnostics_period_s=0.2)
    link = probe()
    stamps, chainage, z_up = bad_input_sequence()
    reference = Reference()
    link.feed(reference, stamps, chainage, z_up)
    counts = reference.engine.counts
    assert all(counts[kind] >= 1 for kind in REJECTION_KINDS), counts
    assert counts['gap'] == 2, counts
    assert counts['speed_out_of_range'] == 2, counts
    node_stamps, node_forces = link.received()
    ref_stamps, ref_forces = reference.arrays()
    np.testing.assert_array_equal(node_stamps, ref_stamps)
    assert np.all(np.isfinite(node_forces))
    np.testing.assert_allclose(node_forces, ref_forces, rtol=1e-9,
                               atol=1e-9 * np.abs(ref_forces).max())
    # Three segments (start, after the chainage gap, after the time gap), each on its grid.
    breaks = np.flatnonzero(np.diff(node_stamps) != PERIOD_NS)
    assert breaks.size == 2
    assert node.is_running()

    accepted = str(reference.engine.accepted_count)

    def final_status():
        for status in reversed(list(link.diagnostics)):
            if diagnostics_values(status)['accepted'] == accepted:
                return status
        return None

    assert link.wait_until(lambda: final_status() is not None, timeout_s=5.0)
    values = diagnostics_values(final_status())
    for kind, count in counts.items():
        assert values[kind] == str(count), (kind, values)
    assert values['state_faults'] == '0'
    assert values['outputs'] == str(reference.count)
    # The warnings (throttled per kind) named the kinds; some period saw the rejections.
    log = node.log_text()
    for kind in REJECTION_KINDS + ('gap',):
        assert f'of kind {kind}' in log, kind
    statuses = list(link.diagnostics)
    assert any(s.level == DiagnosticStatus.WARN and 'rejected' in s.message for s in statuses)
    assert all(s.name == 'dynamics_node: input stream' and s.hardware_id == 'vt_dynamics'
               for s in statuses)
    # Silence: after 2 s without input the status warns.
    assert link.wait_until(
        lambda: 'no input for' in link.diagnostics[-1].message,
        timeout_s=5.0)


def test_live_damping_change_continuous_and_invalid_rejected(start_node, probe):
    node = start_dynamics_node(start_node)
    link = probe()
    stamps, chainage, z_up = ore_samples(1400, seed=5)
    unchanged = Reference()
    changed = Reference()

    class Both:
        count = property(lambda self: changed.count)

        def push(self, *sample):
            changed.push(*sample)
            unchanged.push(*sample)

    both = Both()
    link.feed(both, stamps[:600], chainage[:600], z_up[:600])
    switch = changed.count
    result = link.set_double('primary_damping_ratio', 0.35)
    assert result.successful, result.reason
    changed.engine.set_parameters(table1().with_damping_ratios(primary=0.35))
    assert link.wait_until(lambda: 'model rebuilt' in node.log_text(), 5.0)
    link.feed(both, stamps[600:1000], chainage[600:1000], z_up[600:1000])
    for bad in (-1.0, 10.0):
        result = link.set_double('primary_damping_ratio', bad)
        assert not result.successful
        assert 'primary_damping_ratio' in result.reason and '(0, 5)' in result.reason
    assert link.get_values(['primary_damping_ratio']) == {'primary_damping_ratio': 0.35}
    link.feed(both, stamps[1000:], chainage[1000:], z_up[1000:])

    node_stamps, node_forces = link.received()
    ref_stamps, ref_forces = changed.arrays()
    np.testing.assert_array_equal(node_stamps, ref_stamps)
    np.testing.assert_allclose(node_forces, ref_forces, rtol=1e-9,
                               atol=1e-9 * np.abs(ref_forces).max())
    # The change took effect: later forces differ from the unchanged model's ...
    _, unchanged_forces = unchanged.arrays()
    np.testing.assert_allclose(node_forces[:switch], unchanged_forces[:switch], rtol=1e-9,
                               atol=1e-9 * np.abs(unchanged_forces).max())
    late = slice(switch + 2000, None)
    difference = np.abs(node_forces[late] - unchanged_forces[late]).max()
    assert difference > 0.05 * np.abs(unchanged_forces[late]).max()
    # ... and continuously: the step across the switch is within the step changes of the
    # second before it (a state reset or a re-started model would jump by kN).
    before = max_step_change(node_forces[switch - 1000:switch])
    across = np.abs(node_forces[switch] - node_forces[switch - 1])
    assert np.all(across <= 1.5 * before), (across, before)


def test_parameter_files_and_overrides_then_sigint(start_node, probe, tmp_path):
    vehicle = tmp_path / 'vehicle.yaml'
    vehicle.write_text('/**:\n  ros__parameters:\n    carbody_mass_kg: 30000.0\n'
                       '    secondary_damping_ratio: 0.15\n    carbody_bending_modes: 3\n')
    options = CONFIG_DIR / 'dynamics_node.yaml'
    node = start_node('dynamics_node', params={'primary_damping_ratio': 0.3},
                      args=['--ros-args', '--params-file', str(vehicle), '--params-file',
                            str(options)])
    node.wait_for_log('ready: ', timeout_s=30.0)
    link = probe()
    expected = VehicleTrackParameters.from_dict({
        'carbody_mass_kg': 30000.0, 'carbody_bending_modes': 3,
        'primary_damping_ratio': 0.3, 'secondary_damping_ratio': 0.15})
    values = link.get_values(['carbody_mass_kg', 'carbody_bending_modes',
                              'primary_damping_ratio', 'secondary_damping_ratio', 'rate_hz',
                              'input_depth', 'static_wheel_load_n'])
    assert values == {'carbody_mass_kg': 30000.0, 'carbody_bending_modes': 3,
                      'primary_damping_ratio': 0.3, 'secondary_damping_ratio': 0.15,
                      'rate_hz': 1000.0, 'input_depth': 1000,
                      'static_wheel_load_n': expected.static_wheel_load_n}
    # The forces are those of that parameter set.
    stamps, chainage, z_up = ore_samples(300)
    reference = Reference(expected)
    link.feed(reference, stamps, chainage, z_up)
    np.testing.assert_allclose(link.received()[1], reference.arrays()[1], rtol=1e-9,
                               atol=1e-6)
    # Read-only parameters stay.
    assert not link.set_double('carbody_mass_kg', 1.0).successful
    node.send_signal(signal.SIGINT)
    assert node.wait(timeout_s=10.0) == 0


@pytest.mark.parametrize('params, fragment', [
    ({'primary_damping_ratio': 7.0}, 'primary_damping_ratio = 7.0'),
    ({'carbody_modal_damping_ratio': 0.0}, 'carbody_modal_damping_ratio = 0.0'),
    ({'rate_hz': 3000.0}, 'rate_hz = 3000.0'),
    ({'input_reliability': 'sometimes'}, 'input_reliability'),
])
def test_bad_parameters_exit_1_with_one_line(tmp_path, params, fragment):
    # The node exits while starting; its domain is still one of this worker's own.
    node = NodeProcess('dynamics_node', params=params, log_path=tmp_path / 'log',
                       env=isolated_ros_env()).start()
    assert node.wait(timeout_s=30.0) == 1
    lines = node.log_text().strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith('error: ') and fragment in lines[0], lines
