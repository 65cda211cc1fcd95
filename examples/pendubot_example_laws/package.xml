<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pendubot_example_laws</name>
  <version>0.1.0</version>
  <description>An example balance law for the Pendubot lab in a package of its own: LQR with integral action on the q1 error.</description>
  <maintainer email="pendubot-lab@example.org">Pendubot lab emulator maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>pendubot_controller</exec_depend>
  <exec_depend>pendubot_model</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
