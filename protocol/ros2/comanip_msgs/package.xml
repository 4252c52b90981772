<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>comanip_msgs</name>
  <version>0.1.0</version>
  <description>
    The messages of comanip, a human-robot co-manipulation cell (GP-MPC impedance planning): robot state and
    command, impedance plans, belief over the person's goals, ergonomics, driver, sensing and recorder status.
    The msg/ files are copies of comanip's protocol/msg/comanip_msgs, checked equal by its tests.
  </description>
  <maintainer email="comanip@example.invalid">comanip</maintainer>
  <license>Apache-2.0</license>

  <buildtool_depend>ament_cmake</buildtool_depend>
  <buildtool_depend>rosidl_default_generators</buildtool_depend>

  <depend>geometry_msgs</depend>
  <depend>std_msgs</depend>

  <exec_depend>rosidl_default_runtime</exec_depend>

  <member_of_group>rosidl_interface_packages</member_of_group>

  <export>
    <build_type>ament_cmake</build_type>
  </export>
</package>
