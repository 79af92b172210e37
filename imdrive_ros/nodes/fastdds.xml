<?xml version="1.0" encoding="UTF-8" ?>
<!-- Fast DDS profile of the imdrive nodes (FASTRTPS_DEFAULT_PROFILES_FILE, set by the nodes
     and `imdrive launch` unless you set your own). Reliable writers send a heartbeat every
     50 ms instead of every 3 s, so readers acknowledge the last samples of a run quickly
     and a finished node can leave without losing them (Publisher.wait_for_all_acked). -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <data_writer profile_name="imdrive_default_writer" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </data_writer>
</profiles>
