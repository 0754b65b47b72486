# How far one joint may be from its setpoint (control_msgs 5.8.0's definition; comments
# are ours). 0 = keep the server's default; -1 (any negative value here) = no check.

string name
# rad (revolute) or m (prismatic)
float64 position
# rad/s or m/s
float64 velocity
# rad/s^2 or m/s^2
float64 acceleration
