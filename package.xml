<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>snakebot_ros</name>
  <version>0.1.0</version>
  <description>
    Co-evolution of active sensing (one laser range finder per segment) and sidewinding gaits of a
    simulated 15-segment snake robot on PyBullet, MuJoCo or ODE, and ROS 2 nodes that run the evolved
    controller against the simulation or a real robot speaking the same topics.
  </description>
  <maintainer email="maintainers@snakebot-ros.invalid">snakebot_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>sensor_msgs</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>lifecycle_msgs</exec_depend>
  <exec_depend>visualization_msgs</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <!-- Not in rosdep's base keys: install with pip (see README). The ODE engine builds against
       libode-dev from the system's packages (apt-get install libode-dev). -->
  <exec_depend>python3-pybullet-pip</exec_depend>
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-cma-pip</exec_depend>
  <exec_depend>python3-rich-pip</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-foxglove-sdk-pip</exec_depend>

  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
