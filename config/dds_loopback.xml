<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS: every participant's sockets on loopback (and shared memory) only, so that no
     other host can reach the graph's topics and services, whatever it knows of this one.
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST alone limits discovery, not reachability: the
     participants still bind their unicast ports on 0.0.0.0 (docs/hardware_protocol.md,
     "Who can reach the ROS side"). Use: export FASTRTPS_DEFAULT_PROFILES_FILE=$PWD/config/dds_loopback.xml -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>loopback_udp</transport_id>
      <type>UDPv4</type>
      <interfaceWhiteList><address>127.0.0.1</address></interfaceWhiteList>
    </transport_descriptor>
    <transport_descriptor>
      <transport_id>shm</transport_id>
      <type>SHM</type>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="loopback_only" is_default_profile="true">
    <rtps>
      <userTransports><transport_id>loopback_udp</transport_id><transport_id>shm</transport_id></userTransports>
      <useBuiltinTransports>false</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
