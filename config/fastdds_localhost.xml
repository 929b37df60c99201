<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Keeps every DDS packet on this machine: loopback UDPv4 plus shared memory.
  Select it with FASTDDS_DEFAULT_PROFILES_FILE=<this file>. With the builtin
  transports off, Fast DDS opens no socket on the external interface, so
  discovery cannot multicast onto the LAN.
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
      <transport_descriptor>
        <transport_id>shm_localhost</transport_id>
        <type>SHM</type>
      </transport_descriptor>
    </transport_descriptors>
    <participant profile_name="localhost_only" is_default_profile="true">
      <rtps>
        <userTransports>
          <transport_id>udp_localhost</transport_id>
          <transport_id>shm_localhost</transport_id>
        </userTransports>
        <useBuiltinTransports>false</useBuiltinTransports>
      </rtps>
    </participant>
  </profiles>
</dds>
