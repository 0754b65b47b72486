"""The minjerk command line (./minjerk) and its launch-less bringup."""
