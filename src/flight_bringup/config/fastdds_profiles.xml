<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS defaults of every process of a run (the launcher points FASTDDS_DEFAULT_PROFILES_FILE
     here). A reliable writer repairs a lost sample only after its next heartbeat, and a reliable
     reader holds every later sample back until then: with the default 3 s heartbeat a node that
     joins mid-flight (a respawned one) can sit seconds on a stream. 50 ms bounds that. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="flight_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
