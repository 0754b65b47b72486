<?xml version="1.0" encoding="UTF-8"?>
<!-- Keeps every DDS participant of the suite on this machine: shared memory plus
     UDPv4 bound to 127.0.0.1, no multicast, the only initial peer 127.0.0.1.
     Fast DDS 2.14 (Jazzy) reads it from FASTRTPS_DEFAULT_PROFILES_FILE.
     The endpoint profiles below apply to the processes that set RMW_FASTRTPS_USE_QOS_FROM_XML=1:
     the front doors and the planner, which take huge requests (minjerk_common.memory); elsewhere
     rmw_fastrtps imposes its own history memory policy and publish mode. The ROS QoS a node asks
     for (reliability, durability, history, depth) applies either way. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_transport</transport_id>
      <type>SHM</type>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>udp_loopback</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList>
        <address>127.0.0.1</address>
      </interfaceWhiteList>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="minjerk_localhost" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_transport</transport_id>
        <transport_id>udp_loopback</transport_id>
      </userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
      <builtin>
        <metatrafficUnicastLocatorList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </metatrafficUnicastLocatorList>
        <initialPeersList>
          <locator><udpv4><address>127.0.0.1</address></udpv4></locator>
        </initialPeersList>
      </builtin>
    </rtps>
  </participant>
  <!-- DYNAMIC: a sample's payload is allocated for it and freed once it is taken. rmw_fastrtps'
       own choice, PREALLOCATED_WITH_REALLOC, grows a history's payloads to the largest sample
       ever received and keeps them: one 10^7-double request left +77 MB resident in its server
       for good (DYNAMIC_REUSABLE keeps it too); with DYNAMIC, +0 MB (README, "Huge requests").
       SYNCHRONOUS: rmw_fastrtps' default publish mode (RMW_FASTRTPS_PUBLICATION_MODE unset), kept:
       the lockstep loop sends each message from its own thread, no hand-over. -->
  <data_writer profile_name="minjerk_writer" is_default_profile="true">
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
    <qos>
      <publishMode>
        <kind>SYNCHRONOUS</kind>
      </publishMode>
    </qos>
  </data_writer>
  <data_reader profile_name="minjerk_reader" is_default_profile="true">
    <historyMemoryPolicy>DYNAMIC</historyMemoryPolicy>
  </data_reader>
</profiles>
