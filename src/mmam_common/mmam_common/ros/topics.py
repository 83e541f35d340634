"""Topic names of the MMAM graph, in one place.

Names are relative, so that a node namespace (``--ros-args -r __ns:=/rig2``) moves a whole
graph. The interface between the plant (simulator or hardware bridge) and the rest of the
graph is the set of ``SENSOR_*`` topics plus :data:`COMMAND`; see docs/interfaces.md.
"""

CLOCK = "/clock"
"""rosgraph_msgs/Clock: simulated time, published by the plant in simulation."""

COMMAND = "mmam/command"
"""mmam_msgs/ActuatorCommand: coil and base voltages, from the controller (or PRBS node)."""

EXTERNAL_FORCE = "mmam/external_force"
"""mmam_msgs/ExternalForce: a force pulse on the beam tip (the steel-ball strike)."""

TRUTH = "mmam/truth"
"""mmam_msgs/PlantState: ground truth of the simulated plant (simulation only)."""

SENSOR_LVDT = "mmam/lvdt"
"""mmam_msgs/LvdtStroke: proof-mass stroke Y - y."""

SENSOR_ENCODER = "mmam/encoder"
"""mmam_msgs/BaseEncoder: base motor encoder and slide position X."""

SENSOR_ACCEL = "mmam/accel"
"""mmam_msgs/TipAcceleration: tip accelerometer, every 2 ms."""

SENSOR_VISION = "mmam/vision"
"""mmam_msgs/VisionPosition: landmark vision, every N x 2 ms."""

ESTIMATE = "mmam/estimate"
"""mmam_msgs/EndPointEstimate: the multirate Kalman estimate of y and y_dot."""

SETPOINT = "mmam/setpoint"
"""mmam_msgs/Setpoint: the end-point setpoint y_ref (and its rate) the controller tracks; none = 0."""

CONTROLLER_STATUS = "mmam/controller/status"
"""mmam_msgs/ControllerStatus."""

GRAPH_ENDPOINTS = "mmam/graph/endpoints"
"""mmam_msgs/NodeEndpoints: each node's matched endpoints, the lockstep start-up handshake."""

DIAGNOSTICS = "/diagnostics"
"""diagnostic_msgs/DiagnosticArray: health of every node."""

ALL_GRAPH_TOPICS = (
    COMMAND,
    EXTERNAL_FORCE,
    TRUTH,
    SENSOR_LVDT,
    SENSOR_ENCODER,
    SENSOR_ACCEL,
    SENSOR_VISION,
    ESTIMATE,
    SETPOINT,
    CONTROLLER_STATUS,
)
"""The graph's own data topics (what the recorder takes by default), without /clock. ``mmam/setpoint``
is among them so that a move's bag shows what was asked (a bag without setpoints: none was sent)."""

BEAM = "mmam/beam"
"""visualization_msgs/MarkerArray: the rig drawn at ~30 Hz (beam shape, slide, proof mass, landmark;
truth and estimate), by the ``beam_view`` node; not in ALL_GRAPH_TOPICS: recorded when asked."""

ESTOP = "mmam/estop"
"""mmam_msgs/EStop: the rig's e-stop input (engaged: the bridge disarms at once and refuses to arm)."""

CAMERA_IMAGE = "mmam/camera/image"
"""sensor_msgs/Image (mono8): the landmark camera's frames, stamped at exposure (camera driver or
the rig's camera emulator); the camera vision node turns them into ``mmam/vision``."""
