"""
The package's contract with the programs around it, in one place and free of ROS.

Topic names, message types, frame ids, stamp conversions, diagnostics levels and key names,
and the log lines that other code waits for. The nodes, the CLI, the test kit, the tests and
the documentation generator (``doc/generate.py``) take them from here: change a name here and
every side follows.

Topic names are relative (they resolve in the node's namespace, so two vehicles run side by
side in ``/train_a`` and ``/train_b``), except ``/diagnostics`` and ``/clock``, which ROS tools
expect at the root. :func:`absolute` gives the name a topic has in a namespace, as bags and
``ros2 topic`` show it.
"""

#: Nanoseconds per second (stamps are integer nanoseconds throughout the package).
NANOSECONDS_PER_SECOND = 1_000_000_000

#: Axle numbers, front to rear (REP 103 x forward: axle 1 leads).
AXLES = (1, 2, 3, 4)

# --- Topics -------------------------------------------------------------------------------
#: Input of the dynamics node: vertical irregularity samples (x = chainage [m], z = up [m]).
IRREGULARITY_TOPIC = 'track/irregularity'
#: D1 longitudinal-level standard deviation per 200 m window (force monitor; point.x =
#: window centre chainage [m], point.z = standard deviation [m]).
TRACK_QUALITY_TOPIC = 'track/quality'
#: Dynamic wheel/rail force Delta Q per axle (force.z [N], positive pressing the rail).
FORCE_TOPICS = tuple(f'wheel_force/axle_{axle}' for axle in AXLES)
#: How documentation and parameter descriptions name any one of them.
FORCE_TOPIC_FAMILY = 'wheel_force/axle_N'
#: All four axles, every published step of one input sample per message (see io/cdr.py).
BATCH_TOPIC = 'wheel_force/batch'
#: The force monitor's sliding RMS of Delta Q per axle.
RMS_TOPICS = tuple(f'{topic}/rms' for topic in FORCE_TOPICS)
#: The force monitor's one-sided PSD of Delta Q per axle.
PSD_TOPICS = tuple(f'{topic}/psd' for topic in FORCE_TOPICS)
#: The force monitor's predicted sigma_Q per axle (force.z [N]; plot +/- it around the force).
PREDICTED_RMS_TOPICS = tuple(f'{topic}/predicted' for topic in RMS_TOPICS)
#: The model's predicted force PSD per axle at the current speed, laid out as the measured one.
PREDICTED_PSD_TOPICS = tuple(f'{topic}/predicted' for topic in PSD_TOPICS)
#: One-third-octave band RMS of Delta Q per axle [N], measured (a short array plotting tools
#: show; the band centres are in the layout label).
PSD_BAND_TOPICS = tuple(f'{topic}/psd_bands' for topic in FORCE_TOPICS)
#: The same bands from the model's predicted PSD.
PREDICTED_PSD_BAND_TOPICS = tuple(f'{topic}/predicted' for topic in PSD_BAND_TOPICS)
#: The carbody points whose vertical acceleration the dynamics node publishes: above the front
#: bogie pivot (bogie 1, axles 1-2), the carbody centre, above the rear pivot.
CARBODY_POINTS = ('front', 'centre', 'rear')
#: Vertical carbody acceleration per point (``geometry_msgs/AccelStamped``, accel.linear.z
#: [m/s^2], positive up per REP 103; rigid bounce, pitch and the bending modes).
ACCELERATION_TOPICS = tuple(f'carbody/acceleration/{point}' for point in CARBODY_POINTS)
#: How documentation and parameter descriptions name any one of them.
ACCELERATION_TOPIC_FAMILY = 'carbody/acceleration/front|centre|rear'
#: The three points, every published step, up to 50 consecutive steps per message (fewer at a
#: segment's end or after 50 ms of wall time; see io/cdr.py): what the force monitor's ride
#: comfort takes (one message per 50 ms, not three per step).
ACCELERATION_BATCH_TOPIC = 'carbody/acceleration/batch'
#: The force monitor's ride comfort per point, measured over its window and predicted
#: (``std_msgs/Float64MultiArray``, labelled: a_wz [m/s^2] and Sperling's Wz [-]).
COMFORT_TOPIC = 'carbody/comfort'
#: The vehicle speed the dynamics node implies from its input's stamps and chainages
#: (``geometry_msgs/TwistStamped`` in :data:`VEHICLE_FRAME`, twist.linear.x [m/s] forward along
#: the track), sent with every status period and latched (transient local, depth 1): what the
#: force monitor predicts with.
SPEED_TOPIC = 'vehicle/speed'
#: A node's state and counters as numbers, in the node's private namespace (``~/state``:
#: ``/<namespace>/<node>/state``; ``std_msgs/Float64MultiArray``, one row, ``layout.dim[0].label``
#: the field names joined by :data:`STATE_LABEL_SEPARATOR`), sent with every status period and
#: latched: what programs (the test kit, the demo, ``apply-advice``, the benchmarks) read. The
#: dynamics node's fields are its input-stream status keys (``accepted``, ``published_steps``,
#: ...), the force monitor's ``<status>/<key>`` (``stream/received``, ``axle_4/...``).
#: ``/diagnostics`` says the same in words, for people and aggregators.
STATE_TOPIC = '~/state'
#: The default node names (each may be renamed with ``__node:=``).
DYNAMICS_NODE_NAME = 'dynamics_node'
MONITOR_NODE_NAME = 'force_monitor'
#: Joins the field names of a state message's label.
STATE_LABEL_SEPARATOR = '|'
#: ROS diagnostics (root namespace by convention).
DIAGNOSTICS_TOPIC = '/diagnostics'
#: Parameter changes of every node (root namespace by ROS convention).
PARAMETER_EVENTS_TOPIC = '/parameter_events'
#: Simulated time published by ``replay --clock`` (root namespace by convention).
CLOCK_TOPIC = '/clock'


def absolute(topic, namespace='/'):
    """
    Return the fully qualified name of ``topic`` in ``namespace``.

    >>> absolute('track/irregularity')
    '/track/irregularity'
    >>> absolute('wheel_force/batch', '/train_a')
    '/train_a/wheel_force/batch'
    >>> absolute('/diagnostics', '/train_a')
    '/diagnostics'
    """
    if topic.startswith('/'):
        return topic
    return namespace.rstrip('/') + '/' + topic


# --- The track estimator (issue 24) -------------------------------------------------------
#: The accelerometers the estimator knows, front to rear: axle boxes, bogie frames (centre),
#: carbody points; also their frame ids. The order is the estimator's measurement vector.
SENSOR_NAMES = (tuple(f'axle_box_{axle}' for axle in AXLES) + ('bogie_1', 'bogie_2')
                + ('carbody_front_pivot', 'carbody_centre', 'carbody_rear_pivot'))
#: Measured vertical acceleration per sensor (``geometry_msgs/AccelStamped``, accel.linear.z
#: [m/s^2], positive up, gravity removed; header.frame_id = the sensor's name).
SENSOR_TOPICS = tuple(f'sensors/acceleration/{name}' for name in SENSOR_NAMES)
#: How documentation names any one of them.
SENSOR_TOPIC_FAMILY = 'sensors/acceleration/<sensor>'
#: Vehicle speed (``geometry_msgs/TwistStamped``, twist.linear.x [m/s], forward).
SPEED_TOPIC = 'vehicle/speed'
SPEED_TYPE = 'geometry_msgs/msg/TwistStamped'
#: The estimator's outputs live under this namespace, mirroring the dynamics node's topics.
ESTIMATE_PREFIX = 'estimate/'
#: Filtered irregularity under each axle (PointStamped as ``track/irregularity``: point.x =
#: the axle's chainage [m], point.z = irregularity [m, up]) and its standard deviation
#: (point.z [m]).
ESTIMATE_AXLE_IRREGULARITY_TOPICS = tuple(
    f'{ESTIMATE_PREFIX}{IRREGULARITY_TOPIC}/axle_{axle}' for axle in AXLES)
ESTIMATE_AXLE_IRREGULARITY_STD_TOPICS = tuple(
    f'{topic}/std' for topic in ESTIMATE_AXLE_IRREGULARITY_TOPICS)
#: The smoothed profile (fixed lag): one PointStamped per profile node, as the
#: ``track/irregularity`` input of a dynamics node; and its standard deviation.
ESTIMATE_IRREGULARITY_TOPIC = ESTIMATE_PREFIX + IRREGULARITY_TOPIC
ESTIMATE_IRREGULARITY_STD_TOPIC = ESTIMATE_IRREGULARITY_TOPIC + '/std'
#: Estimated Delta Q per axle (WrenchStamped as ``wheel_force/axle_N``) and its std.
ESTIMATE_FORCE_TOPICS = tuple(ESTIMATE_PREFIX + topic for topic in FORCE_TOPICS)
ESTIMATE_FORCE_STD_TOPICS = tuple(f'{topic}/std' for topic in ESTIMATE_FORCE_TOPICS)

#: The topics as bags recorded in the root namespace hold them.
BAG_IRREGULARITY_TOPIC = absolute(IRREGULARITY_TOPIC)
BAG_FORCE_TOPICS = tuple(absolute(topic) for topic in FORCE_TOPICS)
BAG_BATCH_TOPIC = absolute(BATCH_TOPIC)
BAG_ACCELERATION_TOPICS = tuple(absolute(topic) for topic in ACCELERATION_TOPICS)
#: What ``record`` records by default: the model's input, its forces and carbody
#: accelerations, and the diagnostics.
RECORDED_TOPICS = ((BAG_IRREGULARITY_TOPIC,) + BAG_FORCE_TOPICS + BAG_ACCELERATION_TOPICS
                   + (DIAGNOSTICS_TOPIC,))

#: The ROS distribution the bags declare (``ros_distro`` of ``metadata.yaml``).
ROS_DISTRO = 'jazzy'

# --- Message types ------------------------------------------------------------------------
IRREGULARITY_TYPE = 'geometry_msgs/msg/PointStamped'
TRACK_QUALITY_TYPE = 'geometry_msgs/msg/PointStamped'
FORCE_TYPE = 'geometry_msgs/msg/WrenchStamped'
BATCH_TYPE = 'trajectory_msgs/msg/JointTrajectory'
RMS_TYPE = 'geometry_msgs/msg/WrenchStamped'
PSD_TYPE = 'std_msgs/msg/Float64MultiArray'
PSD_BAND_TYPE = 'std_msgs/msg/Float64MultiArray'
ACCELERATION_TYPE = 'geometry_msgs/msg/AccelStamped'
ACCELERATION_BATCH_TYPE = 'trajectory_msgs/msg/JointTrajectory'
COMFORT_TYPE = 'std_msgs/msg/Float64MultiArray'
DIAGNOSTICS_TYPE = 'diagnostic_msgs/msg/DiagnosticArray'
SPEED_TYPE = 'geometry_msgs/msg/TwistStamped'
STATE_TYPE = 'std_msgs/msg/Float64MultiArray'
CLOCK_TYPE = 'rosgraph_msgs/msg/Clock'

#: Every topic of one vehicle (relative names) with its type: what a viewer shows.
VEHICLE_TOPICS = (
    ((IRREGULARITY_TOPIC, IRREGULARITY_TYPE),)
    + tuple((topic, FORCE_TYPE) for topic in FORCE_TOPICS)
    + ((BATCH_TOPIC, BATCH_TYPE),)
    + tuple((topic, RMS_TYPE) for topic in RMS_TOPICS + PREDICTED_RMS_TOPICS)
    + tuple((topic, PSD_TYPE) for topic in PSD_TOPICS + PREDICTED_PSD_TOPICS)
    + tuple((topic, PSD_BAND_TYPE) for topic in PSD_BAND_TOPICS + PREDICTED_PSD_BAND_TOPICS)
    + tuple((topic, ACCELERATION_TYPE) for topic in ACCELERATION_TOPICS)
    + ((ACCELERATION_BATCH_TOPIC, ACCELERATION_BATCH_TYPE), (COMFORT_TOPIC, COMFORT_TYPE))
    + ((TRACK_QUALITY_TOPIC, TRACK_QUALITY_TYPE), (SPEED_TOPIC, SPEED_TYPE))
    + tuple((f'{name}/state', STATE_TYPE) for name in (DYNAMICS_NODE_NAME, MONITOR_NODE_NAME))
    + ((DIAGNOSTICS_TOPIC, DIAGNOSTICS_TYPE),))

# --- Frame ids ----------------------------------------------------------------------------
#: Frame of the irregularity samples (x along the track).
TRACK_FRAME = 'track'
#: Frame of each axle's force message.
AXLE_FRAMES = tuple(f'axle_{axle}' for axle in AXLES)
#: Frame of the batched force message (joint names are the axle frames).
VEHICLE_FRAME = 'vehicle'
#: Frame of each carbody acceleration message (REP 103: z up), per :data:`CARBODY_POINTS`.
CARBODY_FRAMES = ('carbody_front_pivot', 'carbody_centre', 'carbody_rear_pivot')
#: Frame of the batched acceleration message (joint names are the carbody frames).
CARBODY_FRAME = 'carbody'


# --- Stamps -------------------------------------------------------------------------------
def stamp_to_ns(stamp):
    """Return a ``builtin_interfaces/Time`` (anything with ``sec``, ``nanosec``) in ns."""
    return stamp.sec * NANOSECONDS_PER_SECOND + stamp.nanosec


def ns_to_sec_nanosec(stamp_ns):
    """
    Split integer nanoseconds into ``(sec, nanosec)`` as a ``builtin_interfaces/Time`` has.

    >>> ns_to_sec_nanosec(1_500_000_001)
    (1, 500000001)
    """
    return divmod(int(stamp_ns), NANOSECONDS_PER_SECOND)


# --- Diagnostics --------------------------------------------------------------------------
#: ``diagnostic_msgs/DiagnosticStatus`` levels.
OK, WARN, ERROR, STALE = 0, 1, 2, 3
#: Suffix of the dynamics node's status name (``<node name>: input stream``).
NODE_STATUS_SUFFIX = ': input stream'


def state_topic(node_name, namespace='/'):
    """
    Return the fully qualified state topic (:data:`STATE_TOPIC`) of a node.

    >>> state_topic('dynamics_node')
    '/dynamics_node/state'
    >>> state_topic('force_monitor', '/train_a')
    '/train_a/force_monitor/state'
    """
    return absolute(f'{node_name}/{STATE_TOPIC[2:]}', namespace)


def status_prefix(namespace, node_name):
    """
    Return how a node's diagnostics statuses start: its fully qualified name, no leading '/'.

    Statuses of all vehicles share the root ``/diagnostics``, so the name tells the vehicles
    apart (the node names repeat in every namespace).

    >>> status_prefix('/', 'force_monitor')
    'force_monitor'
    >>> status_prefix('/train_1', 'dynamics_node')
    'train_1/dynamics_node'
    """
    return (namespace.strip('/') + '/' + node_name).lstrip('/')


def status_namespace(status_name):
    """
    Return the namespace of the node that published a status named by :func:`status_prefix`.

    >>> status_namespace('train_1/dynamics_node: input stream')
    '/train_1'
    >>> status_namespace('dynamics_node: input stream')
    '/'
    """
    node = status_name.partition(': ')[0]
    return '/' + node.rpartition('/')[0]


#: Diagnostics keys read by other programs (the kit, the demo, the benchmarks).
ACCEPTED = 'accepted'
PUBLISHED_STEPS = 'published_steps'
INPUT_LOST = 'input_lost'
INPUT_LOSS_EVENTS = 'input_loss_events'
INPUT_MISSED_AT_START = 'input_missed_at_start'
INPUT_RECEIVED = 'input_received'
MALFORMED_INPUTS = 'malformed_inputs'
OUTPUT_RETRIES = 'output_retries'
BATCH_MESSAGES = 'batch_messages'
STATE_FAULTS = 'state_faults'
#: Samples where the linear model gives a negative total wheel load Q0 + dQ (lift-off).
CONTACT_LOSS_SAMPLES = 'contact_loss_samples'
IMPLIED_SPEED = 'implied_speed_mps'
RECEIVED = 'received'
MATCHED_TOPICS = 'matched_topics'
SUBSCRIBED_TOPICS = 'subscribed_topics'
RMS_WINDOW = 'rms_window_n'
RMS_RUN = 'rms_run_n'
PREDICTED_SIGMA = 'predicted_sigma_n'
#: The monitor's ride comfort status keys (per point: ``<key>_<point>``).
COMFORT_AWZ = 'a_wz_mps2'
COMFORT_AWZ_PREDICTED = 'a_wz_predicted_mps2'
COMFORT_WZ = 'sperling_wz'
COMFORT_WZ_PREDICTED = 'sperling_wz_predicted'
ACCELERATIONS_RECEIVED = 'acceleration_steps_received'
ACCELERATIONS_LOST = 'acceleration_messages_lost'
#: Suffix of the monitor's ride comfort status name (``<node name>: ride comfort``).
COMFORT_STATUS_SUFFIX = ': ride comfort'

# --- Log lines other code waits for --------------------------------------------------------
#: Every node logs a line starting with this once its topics exist.
READY_LOG = 'ready: '
#: ``record`` ends with a line starting with this (messages written, loss per topic).
RECORD_SUMMARY_LOG = 'record: wrote '
#: ``view`` ends with a line starting with this (messages forwarded, loss per topic).
VIEW_SUMMARY_LOG = 'view: forwarded '


def rejection_log(kind):
    """Return the part of the dynamics node's warning that names a rejection ``kind``."""
    return f'of kind {kind}'
