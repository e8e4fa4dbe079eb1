# The lossless chain: every data stream of every node keeps all samples (reliable, KEEP_ALL),
# so a slow reader holds its writer back instead of losing samples (doc/bags.md, "flow
# control"). One file for all nodes, in any namespace; each node takes the options it has:
#   ros2 launch vt_dynamics vt_dynamics.launch.py lossless:=true
#   dynamics_node --ros-args --params-file config/lossless.yaml
#   vt-dynamics demo --lossless
# A single stream can instead be set with the standard QoS override parameters, e.g.
#   qos_overrides./wheel_force/axle_1.publisher.history: keep_all
/**:
  ros__parameters:
    input_history: keep_all
    input_reliability: reliable
    output_history: keep_all
    output_reliability: reliable
