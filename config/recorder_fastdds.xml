<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of the recorder's participant only (finger_tap/nodes/recorder.py sets it unless the user set a
     profiles file of their own). The default shared-memory port holds 512 messages: a lockstep window of every topic
     (about 1000 at 1 kHz) arriving at once overflowed it, the dropped ones came again only on the writer's next
     heartbeat (3 s), and the loop, which waits for its recorder, stalled that long (0.34x real time instead of 2.6x,
     measured). Here the port holds 16384 messages in a 16 MiB segment; UDP stays on the loopback interface, as
     ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST has it. -->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>finger_tap_recorder_shm</transport_id>
        <type>SHM</type>
        <segment_size>16777216</segment_size>
        <port_queue_capacity>16384</port_queue_capacity>
      </transport_descriptor>
      <transport_descriptor>
        <transport_id>finger_tap_recorder_udp</transport_id>
        <type>UDPv4</type>
        <receiveBufferSize>8388608</receiveBufferSize>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="finger_tap_recorder" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>finger_tap_recorder_shm</transport_id>
          <transport_id>finger_tap_recorder_udp</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
