"""Every topic, service and action name of the suite, defined once.

Absolute names, so that a node's own ``~/`` names and its peers' references
agree. docs/CONVENTIONS.md describes what flows on each.
"""
PLANNER_NODE = "minjerk_planner"
SIM_NODE = "puma_sim"
CONTROLLER_NODE = "ct_pid_controller"

JOINT_STATES = "/joint_states"
EFFORT_COMMAND = "/effort_command"
CLOCK = "/clock"
ROBOT_DESCRIPTION = "/robot_description"
DIAGNOSTICS = "/diagnostics"

PLAN_MOTION = f"/{PLANNER_NODE}/plan_motion"
PLANNER_TRAJECTORY = f"/{PLANNER_NODE}/joint_trajectory"
TIME_PARAMETERIZE = f"/{PLANNER_NODE}/time_parameterize"

SIM_RESET = f"/{SIM_NODE}/reset"
#: who holds the arm (std_msgs/String, transient local): the commander id, "" = free
SIM_COMMANDER = f"/{SIM_NODE}/commander"
#: frees the arm for another commander (std_srvs/Trigger)
SIM_RELEASE = f"/{SIM_NODE}/release"
#: every reset of the sim, and its start-up state (sensor_msgs/JointState, transient local, depth 10):
#: header.stamp = the stamp of the state the reset made, position = its positions
SIM_RESETS = f"/{SIM_NODE}/resets"

EXECUTE_TRAJECTORY = f"/{CONTROLLER_NODE}/execute_trajectory"
#: control_msgs/action/FollowJointTrajectory, for joint_trajectory_controller clients
FOLLOW_JOINT_TRAJECTORY = f"/{CONTROLLER_NODE}/follow_joint_trajectory"
CONTROLLER_TRAJECTORY = f"/{CONTROLLER_NODE}/joint_trajectory"
DESIRED_STATE = f"/{CONTROLLER_NODE}/desired_state"
TRACKING_ERROR = f"/{CONTROLLER_NODE}/tracking_error"
MOTION_SUMMARY = f"/{CONTROLLER_NODE}/motion_summary"


def parameter_service(node: str, verb: str) -> str:
    """``/<node>/<verb>_parameters``, e.g. ("puma_sim", "set") -> the SetParameters service."""
    return f"/{node}/{verb}_parameters"

# Internal endpoints between a loop node and its front door (hidden: a leading underscore). Each
# carries a bounded type, so that what a client sends to the public endpoints above never reaches
# the lockstep loop's processes unbounded (README, "Huge requests").
CONTROLLER_INTAKE_NODE = f"{CONTROLLER_NODE}_intake"
SIM_INTAKE_NODE = f"{SIM_NODE}_intake"
#: front door -> controller: a goal in bounded pieces (minjerk_interfaces/srv/GoalChunk)
GOAL_CHUNK = f"/{CONTROLLER_NODE}/_goal_chunk"
#: front door -> controller: cancel a goal (unique_identifier_msgs/UUID)
GOAL_CANCEL = f"/{CONTROLLER_NODE}/_goal_cancel"
#: controller -> front door: an action goal's feedback and end, in order (minjerk_interfaces/msg/GoalEvent)
GOAL_EVENT = f"/{CONTROLLER_NODE}/_goal_event"
#: front door -> simulator: ~/reset with a bounded request (minjerk_interfaces/srv/BoundedReset)
SIM_BOUNDED_RESET = f"/{SIM_NODE}/_reset"
