"""QoS profiles of the graph, named in one place.

Every data topic is reliable: in lockstep simulation a lost message would stall the loop,
and on the rig a lost sample is worse than a late one (the estimator handles late vision).
Depths cover a few hundred milliseconds of 2 ms traffic so a briefly busy subscriber loses
nothing.
"""

from rclpy.qos import DurabilityPolicy, HistoryPolicy, QoSProfile, ReliabilityPolicy


def _keep_last(depth: int, durability: DurabilityPolicy = DurabilityPolicy.VOLATILE,
               reliability: ReliabilityPolicy = ReliabilityPolicy.RELIABLE) -> QoSProfile:
    """KEEP_LAST ``depth``; reliable and volatile unless said (the module docstring)."""
    return QoSProfile(history=HistoryPolicy.KEEP_LAST, depth=depth, reliability=reliability, durability=durability)


SENSOR_QOS = _keep_last(200)
"""Sensor samples, truth and estimates (2 ms traffic)."""

COMMAND_QOS = _keep_last(200)
"""Actuator commands and external-force requests (as deep as SENSOR_QOS: a recorder lagging
behind a free-running PRBS source lost commands at depth 50)."""

SETPOINT_QOS = _keep_last(200)
"""End-point setpoints (``mmam/setpoint``): reliable (a lost step would leave the tip at the old
setpoint) and as deep as COMMAND_QOS, so a trajectory streamed every 2 ms loses nothing while
the controller is briefly busy. Volatile: a setpoint is a command for now, not a state to replay
to a controller started later."""

STATUS_QOS = _keep_last(50)
"""Controller status and diagnostics."""

LOOP_INPUT_DEPTH_MAX = SENSOR_QOS.depth
"""The ``input_depth`` parameter's top (and default): :data:`SENSOR_QOS`'s depth."""

WALL_CLOCK_INPUT_DEPTH = 2
"""``input_depth`` of the 2 ms loop's subscriptions when it runs on the wall clock (a rig, or
``run_graph --wall-clock``). In lockstep nothing may be lost, so the readers are as deep as
:data:`SENSOR_QOS`; on the wall clock a sample that waited behind others is stale when it is
taken, and a deep queue, once a busy moment has filled it, holds that lag: every later sample
waits as long (measured: a 100 ms stall of the loop became 0.2-1 s of latency that persisted,
docs/benchmarks.md "Composition"). Two, not one: the three samples of one stamp and a second
stamp arriving together after a scheduling hiccup of one period are all kept; a backlog beyond
that is shed (the estimator predicts across the gap, the controller answers the newest stamp),
so the lag per hop stays within two periods."""


def loop_input_qos(profile: QoSProfile, depth: int) -> QoSProfile:
    """``profile`` with KEEP_LAST ``depth`` (the ``input_depth`` parameter of the loop's nodes).

    Raises
    ------
    ValueError
        ``depth`` not an integer in [1, :data:`LOOP_INPUT_DEPTH_MAX`].
    """
    if isinstance(depth, bool) or not isinstance(depth, int) or not 1 <= depth <= LOOP_INPUT_DEPTH_MAX:
        raise ValueError(f"input_depth: expected an integer in [1, {LOOP_INPUT_DEPTH_MAX}], got {depth!r}")
    return _keep_last(depth, profile.durability, profile.reliability)

CLOCK_QOS = _keep_last(1)
"""/clock publisher (rclpy's time source subscribes best-effort, depth 1: compatible)."""

RECORDER_QOS = _keep_last(5000, SENSOR_QOS.durability, SENSOR_QOS.reliability)
"""The recorder's subscriptions: ``SENSOR_QOS`` (reliable, volatile: it matches every graph
publisher) but a deep reader queue. The recorder is not in the lockstep loop; with KEEP_LAST 200
its reader queue dropped samples whenever the Python executor fell 0.4-0.9 s behind a busy
machine (measured: 191 of 4000 commands of an 8 s PRBS run at load 8 on 2 cores). The DDS
receive threads fill the queue independently of the executor, which then catches up.

5000, not KEEP_ALL: Fast DDS bounds a KEEP_ALL reader at 5000 samples anyway (its default
``max_samples``: a backlog of 20 000 kept 5000, the rest lost without a lost-sample event,
measured), another RMW need not. Stated, the bound holds on any RMW: 10 s of a 500 Hz topic, and
at most 5000 samples of about 0.4 kB each (2.0 MB for a backlog of 4900 ``LvdtStroke``, measured
by RSS) per topic: 12 MB for the six per-step topics. That queue, filled once under load and kept by the
allocator, was the recorder's step of 12.6 MB in the 30-minute soak (docs/reliability.md). What
a longer stall loses is named by ``bag_check``'s completeness check (the missing steps per topic).
The bag's ``offered_qos_profiles`` stays the publishers' ``SENSOR_QOS``."""

READINESS_QOS = _keep_last(1, DurabilityPolicy.TRANSIENT_LOCAL)
"""``mmam/graph/endpoints`` publishers (start-up handshake): latched, so that a plant started
after the other nodes still receives each node's last report."""

READINESS_READER_QOS = _keep_last(100, DurabilityPolicy.TRANSIENT_LOCAL)
"""The plant's ``mmam/graph/endpoints`` subscription. Not depth 1: the topic has no key, so a
KEEP_LAST reader keeps ``depth`` samples over *all* writers, and the latched reports of five
nodes arriving together left only the last one (measured: the plant waited for ever for nodes
whose one report had been overwritten, in 4 of 9 stress cycles)."""
