<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>aedist_ros</name>
  <version>0.1.0</version>
  <description>
    AEDist transferability metrics for reinforcement-learning policies, inside MAML, on MuJoCo
    Ant tasks and a MuJoCo 6-bar tensegrity robot, as a ROS 2 node graph recorded to MCAP.
  </description>
  <maintainer email="maintainers@aedist-ros.invalid">aedist_ros maintainers</maintainer>
  <license>Apache-2.0</license>

  <!-- ROS 2 packages the nodes and the launch file import -->
  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <!-- bag/schema.py validates .msg files with ROS 2's own parser -->
  <exec_depend>rosidl_adapter</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>launch</exec_depend>
  <exec_depend>launch_ros</exec_depend>

  <!-- Third-party Python: rosdep keys of rosdistro's rosdep/python.yaml (python3-numpy,
       python3-scipy, python3-matplotlib, python3-pil, python3-tqdm and python3-pytest are
       in it; python3-yaml, python3-torch, python3-gymnasium-pip and python3-mujoco-pip were
       added by the merged rosdistro pull requests 15377, 37485, 38341 and 46859). -->
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-pil</exec_depend>
  <exec_depend>python3-tqdm</exec_depend>
  <exec_depend>python3-torch</exec_depend>
  <!-- pip-only keys (installed by rosdep with pip; a package depending on them cannot be
       released to the ROS buildfarm): mujoco (rosdistro PR 46859: Ubuntu's python3-mujoco
       does not exist, libmujoco-dev is only the C library) and gymnasium (PR 38341). -->
  <exec_depend>python3-mujoco-pip</exec_depend>
  <exec_depend>python3-gymnasium-pip</exec_depend>
  <!-- pip-only with no rosdep key at all: mcap (PyPI mcap, which brings lz4), mcap_ros2 (PyPI
       mcap-ros2-support), safetensors and ray (the study's job graph). rosdep cannot install
       them: use
       `pip install -r requirements.txt` (or `pip install .`, which declares every runtime
       requirement; test/test_package_requirements.py checks that they cover every import). -->

  <test_depend>python3-pytest</test_depend>
  <test_depend>ament_flake8</test_depend>
  <!-- tests only, pip-only without a rosdep key: rosbags (an independent bag reader) -->

  <export>
    <build_type>ament_python</build_type>
  </export>
</package>
