<?xml version="1.0" encoding="UTF-8"?>
<!--
Fast DDS profiles for every fountain_sim process (launch_scripts/env.sh points FASTRTPS_DEFAULT_PROFILES_FILE here).

Readers of /fountain/particles listen on UDP loopback only, so clouds never go through shared memory.
Why: with ROS_AUTOMATIC_DISCOVERY_RANGE=LOCALHOST rmw_fastrtps always adds a shared-memory transport
with Fast DDS's default 512 KiB segment per writing process (FASTDDS_BUILTIN_TRANSPORTS is ignored).
A cloud (100-350 kB, sent as 64 kB fragments) fills most of that segment; when a reader is SIGKILLed,
the fragments queued to its dead port stay referenced, the writer finds no free buffer, and no reader
gets a cloud for 40-150 s while small topics (stats) still flow. A reader with its own unicast locator
makes the writer send it UDP instead: a dead reader then costs only dropped datagrams.
Discovery is unchanged (rmw's LOCALHOST set-up: unicast to 127.0.0.1, no multicast).
The profile is named after the topic: rmw_fastrtps loads a data_reader profile with the topic's name.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <data_reader profile_name="/fountain/particles">
      <unicastLocatorList>
        <locator>
          <udpv4>
            <address>127.0.0.1</address>
          </udpv4>
        </locator>
      </unicastLocatorList>
    </data_reader>
  </profiles>
</dds>
