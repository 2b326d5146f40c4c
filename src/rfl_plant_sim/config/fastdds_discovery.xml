<?xml version="1.0" encoding="UTF-8" ?>
<!--
  Fast DDS participant profile of the RFL nodes (rfl_plant_sim.common.node_main.use_discovery_profile).

  A participant re-announces itself every 0.25 s instead of Fast DDS's default 3 s. Measured on
  the project's 2-core machines (docs/discovery.md): when node processes start a second or two
  apart, as Python nodes do, a pair of participants often does not match on the first
  announcements and waits for the next periodic one. With 3 s a real-time recorder missed the
  controller's first 3 s of commands; with 0.25 s the wait is at most about 0.5 s.

  Used only when FASTDDS_DEFAULT_PROFILES_FILE is unset and no DEFAULT_FASTDDS_PROFILES.xml is in
  the working directory: a profile of your own wins.
-->
<dds xmlns="http://www.eprosima.com">
  <profiles>
    <participant profile_name="rfl_participant" is_default_profile="true">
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
</dds>
