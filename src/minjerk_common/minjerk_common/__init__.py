"""What every node of the suite shares, in one place.

``names`` (topic, service and action names), ``stamps`` (builtin Time <-> integer
nanoseconds), ``joints`` (name-based reordering of joint vectors), ``params``
(one parameter schema per node, declared with ranges and validated on set) and
``spin`` (the node main: clean start-up failure, spin loop, clean Ctrl-C) and
``quoting`` (a client's strings in refusals and logs, quoted short).
``names``, ``stamps``, ``joints`` and ``quoting`` import without rclpy.
"""
