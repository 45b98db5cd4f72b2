<?xml version="1.0"?>
<!--
  The fleet dialect: ArduPilot's dialect (and through it common.xml) plus the
  messages a survey fleet needs between its boats and its coordinator.

  Adding a message is a change to this file alone: the Rust types, the CRC
  table and the raw field layouts are generated from it at build time.

  Ids 43000-43099 are this project's (no dialect included here uses them).
-->
<mavlink>
  <include>ardupilotmega.xml</include>
  <enums>
    <enum name="FLEET_FORMATION_STRATEGY">
      <description>How a boat keeps its place in a formation.</description>
      <entry value="0" name="FLEET_FORMATION_STRATEGY_FIELD">
        <description>Potential field around a virtual leader (seed thesis sec. 7.1): the slot offset is relative to the virtual leader sent in FLEET_VIRTUAL_LEADER, with repulsion from the other boats and obstacles.</description>
      </entry>
      <entry value="1" name="FLEET_FORMATION_STRATEGY_ECHELON">
        <description>A fixed offset from a leader boat (its GLOBAL_POSITION_INT or FOLLOW_TARGET).</description>
      </entry>
      <entry value="2" name="FLEET_FORMATION_STRATEGY_DUCKLING">
        <description>Follow the leader boat along its own track, offset_x metres behind it.</description>
      </entry>
    </enum>
    <enum name="FLEET_OFFSET_FRAME">
      <description>The frame of a formation offset.</description>
      <entry value="0" name="FLEET_OFFSET_FRAME_NED">
        <description>offset_x north, offset_y east, fixed while the leader turns.</description>
      </entry>
      <entry value="1" name="FLEET_OFFSET_FRAME_LEADER">
        <description>offset_x forward along the leader's course, offset_y to its right: the formation turns with the leader.</description>
      </entry>
    </enum>
    <enum name="FLEET_LEADER_STATE">
      <description>What the virtual leader is doing.</description>
      <entry value="0" name="FLEET_LEADER_STATE_WAITING">
        <description>Stopped at a waypoint until every boat is in position (seed algorithm 2).</description>
      </entry>
      <entry value="1" name="FLEET_LEADER_STATE_MOVING">
        <description>Sailing its path.</description>
      </entry>
      <entry value="2" name="FLEET_LEADER_STATE_DONE">
        <description>At the end of its path.</description>
      </entry>
      <entry value="3" name="FLEET_LEADER_STATE_HOLD">
        <description>Stopped by the operator (HOLD), not waiting for the boats.</description>
      </entry>
    </enum>
    <enum name="FLEET_FORMATION_FLAGS" bitmask="true">
      <description>A boat's formation state.</description>
      <entry value="1" name="FLEET_FORMATION_FLAGS_IN_POSITION">
        <description>Within the formation tolerance of its slot.</description>
      </entry>
      <entry value="2" name="FLEET_FORMATION_FLAGS_BLOCKED">
        <description>Cannot reach its slot (an obstacle or another boat in the way).</description>
      </entry>
      <entry value="4" name="FLEET_FORMATION_FLAGS_LEADER_LOST">
        <description>No leader state heard within the timeout.</description>
      </entry>
      <entry value="8" name="FLEET_FORMATION_FLAGS_AVOIDING">
        <description>Repulsion from a boat or obstacle is moving it off its slot.</description>
      </entry>
    </enum>
  </enums>
  <messages>
    <message id="43000" name="FLEET_FORMATION_SLOT">
      <description>Coordinator to boat: the boat's place in a formation. Sent when the formation is planned and repeated at 1 Hz; the boat answers with FLEET_FORMATION_STATUS.</description>
      <field type="uint8_t" name="target_system">System ID of the boat.</field>
      <field type="uint8_t" name="target_component">Component ID of the boat.</field>
      <field type="uint16_t" name="formation_id">Changes whenever the formation is re-planned.</field>
      <field type="uint8_t" name="strategy" enum="FLEET_FORMATION_STRATEGY">How the boat keeps its place.</field>
      <field type="uint8_t" name="slot">This boat's slot, 0-based.</field>
      <field type="uint8_t" name="slot_count">Slots in the formation.</field>
      <field type="uint8_t" name="leader_system">System ID whose state leads: the coordinator (FIELD) or a boat (ECHELON, DUCKLING).</field>
      <field type="uint8_t" name="frame" enum="FLEET_OFFSET_FRAME">Frame of the offset.</field>
      <field type="float" name="offset_x" units="m">Slot offset from the leader: north, or forward.</field>
      <field type="float" name="offset_y" units="m">Slot offset from the leader: east, or right.</field>
      <field type="float" name="safety_radius" units="m">Minimum distance to keep from any other boat at rest (r_min of the seed's eq. 7.11).</field>
    </message>
    <message id="43001" name="FLEET_VIRTUAL_LEADER">
      <description>Coordinator to every boat, 5-10 Hz: the state of the virtual leader a formation sails around, on the fleet's clock, so that a boat can extrapolate it by its age.</description>
      <field type="uint64_t" name="time_usec" units="us">Fleet time of this state.</field>
      <field type="int32_t" name="lat" units="degE7">Latitude.</field>
      <field type="int32_t" name="lon" units="degE7">Longitude.</field>
      <field type="float" name="vn" units="m/s">Velocity north.</field>
      <field type="float" name="ve" units="m/s">Velocity east.</field>
      <field type="float" name="course" units="rad">Course from north, 0..2 pi (kept while stopped, for offsets in the leader frame).</field>
      <field type="float" name="turn_rate" units="rad/s">Rate of change of the course, positive clockwise.</field>
      <field type="float" name="accel" units="m/s/s">Acceleration along the course.</field>
      <field type="uint16_t" name="formation_id">The formation this leader leads.</field>
      <field type="uint16_t" name="seq">Mission item the leader sails towards.</field>
      <field type="uint8_t" name="state" enum="FLEET_LEADER_STATE">What the leader is doing.</field>
    </message>
    <message id="43002" name="FLEET_FORMATION_STATUS">
      <description>Boat to coordinator, 1-5 Hz: how well the boat holds its slot.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Boat time since boot.</field>
      <field type="float" name="error_x" units="m">Slot point minus position, north.</field>
      <field type="float" name="error_y" units="m">Slot point minus position, east.</field>
      <field type="float" name="speed_limit" units="m/s">Fastest speed the boat can hold on its present path (lower in a turn on the outside); the leader keeps below it.</field>
      <field type="float" name="nearest" units="m">Distance to the nearest other boat or obstacle; NaN if none known.</field>
      <field type="uint16_t" name="formation_id">The formation of the slot.</field>
      <field type="uint16_t" name="flags" enum="FLEET_FORMATION_FLAGS" display="bitmask">Formation state.</field>
      <field type="uint8_t" name="slot">The boat's slot.</field>
    </message>
    <message id="43003" name="FLEET_LLI_PROPELLERS">
      <description>Autopilot to its low-level interface (LLI) board, over the boat's own serial link, at the control rate (20 Hz): the command of each thruster. The board holds a command for at most 0.5 s and stops every thruster when none follows (its watchdog), so a hung or unplugged autopilot stops the boat. The board sends HIGHRES_IMU at its IMU rate and one BATTERY_STATUS per bank (id 0 and 1) on the same link.</description>
      <field type="uint32_t" name="time_boot_ms" units="ms">Autopilot time since boot.</field>
      <field type="int16_t[4]" name="pwm">Signed PWM per thruster, -255..255, in the seed's order: forward bow thruster, aft bow thruster, starboard main propeller, port main propeller. Positive pushes the boat forward (the bow thrusters: to starboard).</field>
    </message>
  </messages>
</mavlink>
