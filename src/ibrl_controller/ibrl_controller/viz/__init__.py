"""Rerun visualisation of drives and of the learned Q function (no ROS imports).

- `convert.convert_bag`: a rosbag2 bag -> a `.rrd` recording, columnar (`ibrl rerun <bag>`).
- `live.LiveViz`: the logger the stack calls per step / trial; buffers and sends columns.
- `qviz.log_q_memory`, `qviz.log_policy_slice`: the instance memory and the greedy policy.
- `blueprint.default_blueprint`: the default layout (road, per-step plots, trials, Q views).

Bags are decoded with `rosbags` (CDR without rclpy). See docs/visualisation.md.
"""
