<?xml version="1.0" encoding="UTF-8" ?>
<!--
  fastdds_localhost.xml without shared memory: loopback UDPv4 only, builtin
  transports off, so every DDS packet stays on this machine. For the tests that
  SIGKILL node processes (test/reliability/test_reliability_processes.py): with
  Fast DDS 2.14's SHM transport, a subscriber killed with SIGKILL can stop the
  other subscribers of its topics from receiving (eProsima/Fast-DDS#5469, open);
  CI once saw the test's monitor get no cmd_vel after the recorder and the plant
  were killed. A killed process without SHM ports leaves nothing behind.
-->
<dds xmlns="http://www.eprosima.com/XMLSchemas/fastRTPS_Profiles">
  <profiles>
    <transport_descriptors>
      <transport_descriptor>
        <transport_id>udp_localhost</transport_id>
        <type>UDPv4</type>
        <interfaceWhiteList>
          <address>127.0.0.1</address>
        </interfaceWhiteList>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="localhost_udp_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>udp_localhost</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
        <!--
          Discovery: a participant announces itself 10 times 0.1 s apart at start-up (default 5),
          then every 1 s (default 3 s). Measured here with the defaults, 4 in 16 controller starts
          were discovered after 3.5 s instead of 0.5 s (a missed start-up burst waits for the next
          periodic announcement); with these, 0 in 18. Localhost only, so the extra packets cost nothing.
        -->
        <builtin>
          <discovery_config>
            <initialAnnouncements>
              <count>10</count>
              <period><nanosec>100000000</nanosec></period>
            </initialAnnouncements>
            <leaseAnnouncement><sec>1</sec></leaseAnnouncement>
          </discovery_config>
        </builtin>
      </rtps>
    </participant>
  </profiles>
</dds>
