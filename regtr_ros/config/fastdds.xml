<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for sensor-size point clouds (docs/NODE.md, "Large clouds over DDS").

  Fast DDS's default shared-memory segment (512 KiB) cannot carry one LiDAR sweep (1-6 MB): a
  best-effort writer loses every such sample on one host, and a reliable one only gets through by
  retransmitting. This default participant profile keeps Fast DDS's two built-in transports, with a
  32 MiB shared-memory segment (several sweeps in flight) and 4 MiB UDP socket buffers (between hosts;
  the kernel caps them at net.core.rmem_max / wmem_max). Discovery is left to ROS
  (ROS_AUTOMATIC_DISCOVERY_RANGE, ROS_STATIC_PEERS).

  Export it for every process that publishes or subscribes to the clouds, the driver first of all:
      export FASTRTPS_DEFAULT_PROFILES_FILE=$(ros2 pkg prefix regtr_ros)/share/regtr_ros/config/fastdds.xml
  The launch file does it for the nodes it starts unless the variable is already set.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>regtr_large_shm</transport_id>
        <type>SHM</type>
        <segment_size>33554432</segment_size>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>regtr_large_udp</transport_id>
        <type>UDPv4</type>
        <sendBufferSize>4194304</sendBufferSize>
        <receiveBufferSize>4194304</receiveBufferSize>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="regtr_large_clouds" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>regtr_large_shm</transport_id>
          <transport_id>regtr_large_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
