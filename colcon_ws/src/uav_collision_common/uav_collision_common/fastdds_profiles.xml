<?xml version="1.0" encoding="UTF-8"?>
<!-- Every writer asks its readers to acknowledge what they have not every 50 ms (Fast DDS's default is 3 s), so a
     lost message is sent again soon and a stopping node's wait for its subscribers (delivery.py) is short.
     Loaded through FASTRTPS_DEFAULT_PROFILES_FILE unless that names a file of your own. -->
<profiles xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <publisher profile_name="uav_collision_learning writers" is_default_profile="true">
    <times>
      <heartbeatPeriod><sec>0</sec><nanosec>50000000</nanosec></heartbeatPeriod>
    </times>
  </publisher>
</profiles>
