import os

# The one rule: DDS discovery stays on this machine, also for in-process tests.
os.environ["ROS_AUTOMATIC_DISCOVERY_RANGE"] = "LOCALHOST"
