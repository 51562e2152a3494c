"""The graph's topic names and frame ids: the one place they are written (ARCHITECTURE.md).

Names are relative so that a namespace (``-r __ns:=/bebop1``) moves a whole vehicle.
Pure strings: no rclpy here, so pure code and tests can name topics too.
"""
CLOCK = "/clock"
IMU = "imu"                              # sensor_msgs/Imu, FRD specific force and gyro
ROTOR_SPEEDS = "rotor_speeds"            # sensor_msgs/JointState, rotor_1..4, velocity rad/s
MOCAP_POSE = "optitrack/pose"            # geometry_msgs/PoseStamped, frame world_ned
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

#: ticks per plant/applied_cmd message (0.1 s at 500 Hz: a message per tick would cost the graph ~10 %)
APPLIED_BATCH = 50

WORLD_FRAME = "world_ned"
BODY_FRAME = "base_link_frd"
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
}
