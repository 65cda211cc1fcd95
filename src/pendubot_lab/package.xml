<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>pendubot_lab</name>
  <version>0.1.0</version>
  <description>Running, recording, viewing and analysing the Pendubot lab: graph starter, parameter tool, recorder, live view, in-process loop, experiment, figures, benchmarks, soak and robustness.</description>
  <maintainer email="pendubot-lab@example.org">Pendubot lab emulator maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>pendubot_model</exec_depend>
  <exec_depend>pendubot_msgs_py</exec_depend>
  <exec_depend>pendubot_sim</exec_depend>
  <exec_depend>pendubot_observer</exec_depend>
  <exec_depend>pendubot_controller</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>rclpy</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-websockets</exec_depend>
  <exec_depend>python3-distributed</exec_depend>
  <exec_depend>python3-mcap-pip</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>
  <exec_depend>python3-gymnasium-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
