<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profile for raw images between processes on one machine. Fast DDS's default
  shared-memory segment (512 KiB) is smaller than one 640x480 bgr8 frame (900 KiB), so
  best-effort frames (sensor-data QoS) go through fragmented UDP instead, where more than
  half of them were lost at 20 Hz on this 2-core machine. A 32 MiB segment carries them
  all. Use it with: export FASTRTPS_DEFAULT_PROFILES_FILE=<this file>  (vt-demo does).
-->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <transport_descriptors>
    <transport_descriptor>
      <transport_id>shm_large_data</transport_id>
      <type>SHM</type>
      <segment_size>33554432</segment_size>
      <maxMessageSize>4194304</maxMessageSize>
    </transport_descriptor>
  </transport_descriptors>
  <participant profile_name="visual_tracking_large_data" is_default_profile="true">
    <rtps>
      <userTransports>
        <transport_id>shm_large_data</transport_id>
      </userTransports>
      <useBuiltinTransports>true</useBuiltinTransports>
    </rtps>
  </participant>
</profiles>
