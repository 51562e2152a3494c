<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS default profile of every process of a run (the launcher points FASTRTPS_DEFAULT_PROFILES_FILE,
     which Jazzy's Fast DDS 2.14 reads, and FASTDDS_DEFAULT_PROFILES_FILE, Fast DDS 3's name, here).
     Participants announce themselves every 250 ms instead of every 3 s: with localhost-only
     discovery two processes missed each other's first announcements in about one start of three
     and found each other only ~3 s later (measured with the profile: 10 of 10 within 0.5 s). A
     respawned node met the same delay: it had matched the plant, the plant had not yet matched it. -->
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
</profiles>
