"""Tests of the HIL test kit: isolated env, NodeProcess, RosProbe, measurement functions."""

import math

import numpy as np
import pytest

from vt_dynamics.analysis import measure
from vt_dynamics.ros import domain
from vt_dynamics.ros.domain import (allocate_domain_id, domain_range, isolated_ros_env,
                                    worker_domain_range)
from vt_dynamics.ros.processes import ros_args


def test_domain_ids_unique_and_in_range(monkeypatch):
    monkeypatch.setenv('VT_DYNAMICS_TEST_DOMAINS', '10-39')
    ids = [allocate_domain_id() for _ in range(3)]
    assert len(set(ids)) == 3
    assert all(10 <= domain_id <= 39 for domain_id in ids)
    env = isolated_ros_env()
    assert int(env['ROS_DOMAIN_ID']) not in ids
    assert env['ROS_AUTOMATIC_DISCOVERY_RANGE'] == 'LOCALHOST'
    assert env['PYTHONUNBUFFERED'] == '1'
    assert env['AMENT_PREFIX_PATH']


def test_domain_range_parsing_and_exhaustion(monkeypatch):
    # A fresh allocation record: ids other tests of this process took must not count here.
    monkeypatch.setattr(domain, '_used_domain_ids', {})
    assert domain_range('10-12') == range(10, 13)
    assert domain_range('7') == range(7, 8)
    for bad in ('a-b', '5-2', '90-120'):
        with pytest.raises(ValueError, match='VT_DYNAMICS_TEST_DOMAINS'):
            domain_range(bad)
    # Bookkeeping only (no DDS on it): ids outside the range used by the ROS tests. Once all
    # are used, the least recently handed out comes back first.
    # The first id depends on the process id (sessions started together start apart).
    first = [allocate_domain_id('100-101') for _ in range(2)]
    assert sorted(first) == [100, 101]
    assert [allocate_domain_id('100-101') for _ in range(3)] == first + first[:1]


def test_parallel_workers_get_disjoint_domain_shares():
    for text, workers in (('1-100', 2), ('1-100', 3), ('10-12', 3), ('7', 1)):
        shares = [worker_domain_range(k, workers, text) for k in range(workers)]
        assert [i for share in shares for i in share] == list(domain_range(text))
        assert max(map(len, shares)) - min(map(len, shares)) <= 1
    assert worker_domain_range(1, 2, '1-100') == range(51, 101)
    with pytest.raises(ValueError, match='parallel test workers'):
        worker_domain_range(0, 4, '10-12')
    with pytest.raises(ValueError, match='must be 0 .. 1'):
        worker_domain_range(2, 2, '1-100')


def test_ros_args_formatting():
    assert ros_args({'rate_hz': 2.0, 'enable': True, 'name': 'a', 'gains': [1.0, 2]},
                    params_file='p.yaml', remaps={'in': 'out'}) == [
        '--ros-args', '-p', 'rate_hz:=2.0', '-p', 'enable:=true', '-p', 'name:=a',
        '-p', 'gains:=[1.0, 2]', '--params-file', 'p.yaml', '-r', 'in:=out']
    assert ros_args() == []


def test_count_loss_hand_computed():
    t0_ns, dt_ns = 1_000, 500
    stamps = [t0_ns + k * dt_ns for k in (0, 1, 3, 3, 6)] + [t0_ns + 2 * dt_ns + 200]
    report = measure.count_loss(stamps, t0_ns, dt_ns, n_expected=8)
    # k=2.4 rounds to 2 but lies 200 ns > dt/4 = 125 ns off the grid.
    assert report.expected == 8
    assert report.received == 6
    assert report.duplicates == 1
    assert report.off_grid == 1
    assert report.missing_k.tolist() == [4, 5, 7]
    assert report.missing == 3
    assert measure.count_loss(stamps, t0_ns, dt_ns).expected == 7


def test_latency_stats_hand_computed():
    send = {k: 1_000_000 * k for k in range(5)}
    latency_ms = [1.0, 2.0, 3.0, 4.0]
    receive = {k: send[k] + int(latency_ms[k] * 1e6) for k in range(4)}
    receive['unknown'] = 0
    stats = measure.latency_stats(send, receive)
    assert stats.count == 4
    assert stats.unmatched == 1
    assert stats.p50_s == pytest.approx(2.5e-3, abs=1e-12)
    # linear interpolation: position 0.99 * 3 = 2.97 between 3 ms and 4 ms
    assert stats.p99_s == pytest.approx(3.97e-3, abs=1e-12)
    assert stats.max_s == pytest.approx(4e-3, abs=1e-12)
    assert stats.mean_s == pytest.approx(2.5e-3, abs=1e-12)
    assert math.isnan(measure.latency_stats({1: 0}, {}).p50_s)


def test_period_jitter_hand_computed():
    receive_ns = np.cumsum([0, 10, 12, 8, 10]) * 1_000_000
    stats = measure.period_jitter(receive_ns, nominal_period_s=0.010)
    assert stats.count == 4
    assert stats.mean_period_s == pytest.approx(0.010, abs=1e-12)
    assert stats.std_s == pytest.approx(math.sqrt((0 + 4 + 4 + 0) / 4) * 1e-3, abs=1e-12)
    assert stats.max_deviation_s == pytest.approx(0.002, abs=1e-12)
    with pytest.raises(ValueError, match='at least 2'):
        measure.period_jitter([1])


def test_real_time_factor_hand_computed():
    sim_ns = [0, 1_000_000_000, 2_000_000_000]
    wall_ns = [5_000_000_000, 5_500_000_000, 6_000_000_000]
    assert measure.real_time_factor(sim_ns, wall_ns) == pytest.approx(2.0, rel=1e-12)
    with pytest.raises(ValueError):
        measure.real_time_factor([0, 1], [3, 3])


def test_latest_status_values_takes_the_newest_of_that_name():
    from diagnostic_msgs.msg import DiagnosticArray, DiagnosticStatus, KeyValue

    def array(*statuses):
        message = DiagnosticArray()
        message.status = [DiagnosticStatus(name=name, values=[KeyValue(key='n', value=value)])
                          for name, value in statuses]
        return message
    arrays = [array(('node: a', '1'), ('node: b', '2')), array(('node: a', '3')),
              array(('node: c', '4'))]
    assert measure.latest_status_values(arrays, 'node: a') == {'n': '3'}
    assert measure.latest_status_values(arrays, 'node: b') == {'n': '2'}
    assert measure.latest_status_values(arrays, 'node: x') is None
    assert measure.latest_status_values([], 'node: a') is None
