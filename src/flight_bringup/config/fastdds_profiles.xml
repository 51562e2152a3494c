<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS defaults of every process of a run (the launcher points FASTRTPS_DEFAULT_PROFILES_FILE,
     which Jazzy's Fast DDS 2.14 reads, and FASTDDS_DEFAULT_PROFILES_FILE, Fast DDS 3's name, here).
     Participants announce themselves every 250 ms instead of 3 s: with localhost-only discovery
     two processes missed each other's first announcements in about one start of three, and
     found each other only ~3.2 s later. A reliable writer repairs a lost sample only after its
     next heartbeat, and a reliable reader holds every later sample back until then: with the
     default 3 s heartbeat a node that joins mid-flight (a respawned one) can sit seconds on a
     stream. 50 ms bounds that. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <participant profile_name="flight_participant" is_default_profile="true">
    <rtps>
      <builtin>
        <discovery_config>
          <leaseAnnouncement>
            <sec>0</sec>
            <nanosec>250000000</nanosec>
          </leaseAnnouncement>
        </discovery_config>
      </builtin>
    </rtps>
  </participant>
  <data_writer profile_name="flight_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod>
        <sec>0</sec>
        <nanosec>50000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
