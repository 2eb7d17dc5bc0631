<?xml version="1.0" encoding="UTF-8"?>
<!--
  accel_selfcal: keep DDS (Fast DDS, rmw_fastrtps_cpp) on this machine.

  ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST only limits whom discovery looks for: without
  this profile Fast DDS binds its receiving sockets to 0.0.0.0 (every interface), so a
  publisher elsewhere on the network that knows the ports can feed a node. This default
  participant profile gives Fast DDS
    - shared memory (SHM: data between processes of this machine), and
    - UDPv4 on the loopback interface only (interfaceWhiteList 127.0.0.1): discovery,
      and data where shared memory cannot serve,
  so every socket a node receives on is bound to 127.0.0.1 (test/test_loopback.py reads
  them from /proc). Jazzy's rmw_fastrtps, under LOCALHOST, appends a UDPv4 transport of
  its own without a whitelist: its receive ports are taken by the one below, so all it
  opens are send sockets on ephemeral ports, which no thread reads (the test proves it).

  Used through FASTRTPS_DEFAULT_PROFILES_FILE (the Makefile, test/conftest.py, the demo).
  To open the nodes to a network: unset FASTRTPS_DEFAULT_PROFILES_FILE (or point it at a
  profile of your own) and set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET (README, "DDS:
  loopback by default").
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>accel_selfcal_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>accel_selfcal_udp_loopback</transport_id>
        <type>UDPv4</type>
        <!-- as rmw_fastrtps's LOCALHOST transport: up to 32 participants on this host -->
        <maxInitialPeersRange>32</maxInitialPeersRange>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="accel_selfcal_loopback" is_default_profile="true">
      <rtps>
        <useBuiltinTransports>false</useBuiltinTransports>
        <userTransports>
          <transport_id>accel_selfcal_udp_loopback</transport_id>
          <transport_id>accel_selfcal_shm</transport_id>
        </userTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
