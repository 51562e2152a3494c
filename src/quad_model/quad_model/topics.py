"""The graph's topic names and frame ids: the one place they are written (ARCHITECTURE.md).

Names are relative so that a namespace (``-r __ns:=/bebop1``) moves a whole vehicle.
Pure strings: no rclpy here, so pure code and tests can name topics too.
"""
CLOCK = "/clock"
IMU = "imu"                              # sensor_msgs/Imu, FRD specific force and gyro
ROTOR_SPEEDS = "rotor_speeds"            # sensor_msgs/JointState, rotor_1..4, velocity rad/s
MOCAP_POSE = "optitrack/pose"            # geometry_msgs/PoseStamped, frame map_ned
GROUND_TRUTH = "ground_truth/odom"       # nav_msgs/Odometry, never read by the flight stack
STATE = "state/odom"                     # nav_msgs/Odometry from the EKF, twist in body frame
MOMENT_EXT = "moment_ext"                # geometry_msgs/Vector3Stamped [N m]
ROTOR_CMD = "rotor_cmd"                  # sensor_msgs/JointState, commanded rad/s
APPLIED_CMD = "plant/applied_cmd"        # std_msgs/Float64MultiArray: the commands the plant applied, a
#                                          row [t s, w1..w4 rad/s] per tick, APPLIED_BATCH ticks a message
READY = "flight/ready"                   # std_msgs/String: a node's name once its inputs are all matched
START = "flight/start"                   # std_msgs/String "start", latched: the launcher's go (signed)
FAULT_ACK = "flight/fault_ack"           # std_msgs/String, latched: the launcher applied process fault <data>
PROGRESS = "flight/progress"             # rosgraph_msgs/Clock at 10 Hz sim: the launcher's progress bar
EVENTS = "flight/events"                 # std_msgs/String, JSON: crashes, switches, failsafes, laps
EVENTS_REFUSED = "flight/events_refused"  # std_msgs/String: events the recorder refused (not the run's), kept apart
STREAMS_REFUSED = "flight/refused"       # std_msgs/String, JSON: stream messages the recorder refused (kept apart)
TARGET = "controller/target"             # geometry_msgs/PoseStamped: the controller's current target
REFERENCE = "dfbc/reference"             # nav_msgs/Odometry: the DFBC reference sample
PLAN = "dfbc/plan"                       # nav_msgs/Path, latched: the DFBC's whole min-snap plan (frame map_ned)
MARKERS = "flight/markers"               # visualization_msgs/MarkerArray, latched: the controller's targets,
#                                          gates or track corners and the track line (frame map_ned)
PATH = "flight/path"                     # nav_msgs/Path: the flown path (truth, 10 Hz samples) at 2 Hz sim
ENERGY = "flight/energy"                 # std_msgs/Float64MultiArray [t s, E]: the energy so far, sum of
#                                          ||u||^2 dt of the applied commands (normalized), with each applied batch
TF = "/tf"                               # tf2_msgs/TFMessage: map_ned -> base_link_frd (the EKF's estimate),
#                                          map_ned -> base_link_frd_truth (the plant's truth), at TF_RATE sim
TF_STATIC = "/tf_static"                 # tf2_msgs/TFMessage, latched: map -> map_ned, FRD -> FLU bodies

#: ticks per plant/applied_cmd message (0.1 s at 500 Hz: a message per tick would cost the graph ~10 %)
APPLIED_BATCH = 50

#: Hz (sim) of the dynamic transforms on /tf (a viewer's rate; every tick would cost the graph ~5 %)
TF_RATE = 50.0

# Frames. The graph works in NED (world) and FRD (body), the Bebop's and the paper's convention;
# ROS tools (REP-103/105) expect ENU and FLU: /tf_static relates the two (docs/topics.md)
MAP_FRAME = "map"                        # REP-105 world frame, ENU: x east, y north, z up
WORLD_FRAME = "map_ned"                  # the graph's world frame: x north, y east, z down
BODY_FRAME = "base_link_frd"             # body, FRD: x forward, y right, z down (the EKF's estimate on /tf)
BODY_FLU_FRAME = "base_link"             # the same body, REP-103 FLU: x forward, y left, z up
TRUTH_BODY_FRAME = "base_link_frd_truth"  # the true body (the plant's), FRD
TRUTH_BODY_FLU_FRAME = "base_link_truth"  # the true body, FLU
ROTOR_JOINTS = ("rotor_1", "rotor_2", "rotor_3", "rotor_4")

# ROS message type of each topic, for the recorder and the launcher's graph check
TYPES = {
    CLOCK: "rosgraph_msgs/msg/Clock",
    IMU: "sensor_msgs/msg/Imu",
    ROTOR_SPEEDS: "sensor_msgs/msg/JointState",
    MOCAP_POSE: "geometry_msgs/msg/PoseStamped",
    GROUND_TRUTH: "nav_msgs/msg/Odometry",
    STATE: "nav_msgs/msg/Odometry",
    MOMENT_EXT: "geometry_msgs/msg/Vector3Stamped",
    ROTOR_CMD: "sensor_msgs/msg/JointState",
    APPLIED_CMD: "std_msgs/msg/Float64MultiArray",
    EVENTS: "std_msgs/msg/String",
    EVENTS_REFUSED: "std_msgs/msg/String",
    STREAMS_REFUSED: "std_msgs/msg/String",
    TARGET: "geometry_msgs/msg/PoseStamped",
    REFERENCE: "nav_msgs/msg/Odometry",
    PLAN: "nav_msgs/msg/Path",
    MARKERS: "visualization_msgs/msg/MarkerArray",
    PATH: "nav_msgs/msg/Path",
    ENERGY: "std_msgs/msg/Float64MultiArray",
    TF: "tf2_msgs/msg/TFMessage",
    TF_STATIC: "tf2_msgs/msg/TFMessage",
}

#: the streams of the tick chain: what nodes act on, each from one node of the graph (signed over
#: DDS, guard.StreamSigner; the targets of drop / corrupt faults); the bring-up wires a graph by them
STREAMS = (IMU, ROTOR_SPEEDS, GROUND_TRUTH, MOCAP_POSE, STATE, ROTOR_CMD, MOMENT_EXT)

#: topics published once (or seldom) and latched: a late subscriber still gets them
LATCHED = frozenset({EVENTS, PLAN, MARKERS, TF_STATIC})
