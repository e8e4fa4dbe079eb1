<?xml version="1.0"?>
<?xml-model href="http://download.ros.org/schema/package_format3.xsd" schematypens="http://www.w3.org/2001/XMLSchema"?>
<package format="3">
  <name>vt_dynamics</name>
  <version>0.1.0</version>
  <description>
    Live vertical dynamics of a four-axle passenger railway vehicle with a flexible carbody on an
    elastic track (Mazilu et al.): a streaming state-space engine, a dynamics node publishing the
    per-axle dynamic wheel/rail forces, a force monitor, bag tools and a hardware-in-the-loop kit.
  </description>
  <maintainer email="dev@vt-dynamics.invalid">vt_dynamics developers</maintainer>
  <license>Apache-2.0</license>

  <exec_depend>rclpy</exec_depend>
  <exec_depend>rcl_interfaces</exec_depend>
  <exec_depend>builtin_interfaces</exec_depend>
  <exec_depend>std_msgs</exec_depend>
  <exec_depend>std_srvs</exec_depend>
  <exec_depend>geometry_msgs</exec_depend>
  <exec_depend>diagnostic_msgs</exec_depend>
  <exec_depend>rosgraph_msgs</exec_depend>
  <exec_depend>trajectory_msgs</exec_depend>
  <exec_depend>ament_index_python</exec_depend>
  <exec_depend>python3-numpy</exec_depend>
  <exec_depend>python3-scipy</exec_depend>
  <exec_depend>python3-yaml</exec_depend>
  <exec_depend>python3-matplotlib</exec_depend>
  <exec_depend>python3-rosbags-pip</exec_depend>
  <exec_depend>python3-ruamel.yaml</exec_depend>
  <exec_depend>python3-psutil</exec_depend>
  <!-- vt-dynamics secure: makes the CA and host certificates with the openssl command -->
  <exec_depend>openssl</exec_depend>
  <!-- Optional, pip only (rosdep has no key for it): the [viewer] extra, foxglove-sdk, for
       `vt-dynamics view`; without it that command says how to install it. -->
  <!-- Optional, pip: the [fleet] extra, dask, for many-bag processing and sweeps on a
       dask.distributed cluster; the [parquet] extra, pyarrow, for Parquet tables (CSV
       without it). -->

  <!-- The [docs] extra of setup.py: what `make docs` and rosdoc2 build the documentation
       in doc/ with. -->
  <doc_depend>python3-sphinx</doc_depend>
  <doc_depend>python3-myst-parser</doc_depend>
  <doc_depend>python3-numpydoc</doc_depend>
  <doc_depend>python3-sphinx-rtd-theme</doc_depend>

  <test_depend>ament_flake8</test_depend>
  <test_depend>ament_pep257</test_depend>
  <test_depend>python3-pytest</test_depend>
  <test_depend>python3-pytest-xdist</test_depend>
  <test_depend>python3-hypothesis</test_depend>

  <export>
    <build_type>ament_python</build_type>
    <rosdoc2>rosdoc2.yaml</rosdoc2>
  </export>
</package>
