# Tolerance of one joint (as control_msgs/JointTolerance): 0 = the node's
# parameter for this joint, a negative value = no check.
string name
# rad
float64 position
# rad/s
float64 velocity
# rad/s^2
float64 acceleration
