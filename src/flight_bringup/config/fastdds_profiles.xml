<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS default profile of every process of a run (the launcher points FASTRTPS_DEFAULT_PROFILES_FILE,
     which Jazzy's Fast DDS 2.14 reads, and FASTDDS_DEFAULT_PROFILES_FILE, Fast DDS 3's name, here).
     Participants announce themselves every 250 ms instead of every 3 s: with localhost-only
     discovery two processes missed each other's first announcements in about one start of three
     and found each other only ~3 s later (measured with the profile: 10 of 10 within 0.5 s). A
     respawned node met the same delay: it had matched the plant, the plant had not yet matched it.
     Reliable writers send a heartbeat every 100 ms instead of every 3 s: a sample lost on its way
     (to a reader whose process was stopped, or that is busy) is repaired only after the next
     heartbeat, and a reliable reader holds back every later sample until then. With 3 s, an EKF
     thawed after a freeze got the poses from before the freeze 1.7 s late and the plant flew on
     without it (2 of 12 runs beside two CPU hogs); with 100 ms, 12 of 12 recovered within 0.17 s.
     No cost to the graph's speed could be measured (bench/bench_graph.py, alternated). -->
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
        <nanosec>100000000</nanosec>
      </heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
