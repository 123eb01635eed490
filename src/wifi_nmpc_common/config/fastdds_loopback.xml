<?xml version="1.0" encoding="UTF-8" ?>
<!--
  wifi-nmpc: Fast DDS confined to this machine (the default of every run).
  Every participant uses only a UDPv4 transport restricted to the loopback
  interface and shared memory; no socket is bound on another interface.
  To open the graph to a network (robot and controller on two hosts), unset
  FASTRTPS_DEFAULT_PROFILES_FILE / FASTDDS_DEFAULT_PROFILES_FILE (or point them
  at your own profile) and set ROS_AUTOMATIC_DISCOVERY_RANGE=SUBNET; see README.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>wifi_nmpc_udp_loopback</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>wifi_nmpc_shm</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="wifi_nmpc_loopback" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>wifi_nmpc_udp_loopback</transport_id>
          <transport_id>wifi_nmpc_shm</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
