<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS profiles of every process the project starts (coop_tools.workspace.coop_environment
  points FASTRTPS_DEFAULT_PROFILES_FILE here unless the caller's environment names a file).

  heartbeatPeriod: a reliable writer's periodic heartbeat, by which its readers acknowledge what
  they have and ask for what they lack. Fast DDS's default is 3 s: a node's end-of-run flush
  (wait_for_all_acked) then waited 2-2.7 s for the acknowledgements of its last messages, and a
  sample dropped under load was repaired only at the next heartbeat. 50 ms: the flush takes about
  60 ms. The QoS that ROS sets (reliability, durability, history, depth) still come from ROS.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_writer profile_name="coop_writer" is_default_profile="true">
      <times>
        <heartbeatPeriod>
          <sec>0</sec>
          <nanosec>50000000</nanosec>
        </heartbeatPeriod>
      </times>
    </data_writer>
  </profiles>
</dds>
