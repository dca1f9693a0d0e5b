# recorder_node parameters (ibrl_controller/bag/recorder_node.py; docs/recording.md).
#   ros2 run ibrl_controller recorder_node --ros-args --params-file config/recorder.yaml
#   ibrl bag record --params-file config/recorder.yaml
/**:
  ros__parameters:
    # What to record. Both lists empty ([""] counts as empty) = every topic on the graph.
    # topics: exact names; regex: Python regular expressions, matched against the whole name.
    topics: [""]
    regex: [""]
    # Never recorded (regular expressions, whole name; an exact name matches itself).
    exclude: ["/rosout", "/parameter_events", ".*/_action/.*", ".*/_service_event"]
    # Where: <output_dir>/<name_prefix>_YYYYmmdd_HHMMSS/ (relative to the working directory);
    # bag_name, if set, replaces the timestamped name (a path with '/' is used as it is).
    output_dir: bags
    name_prefix: ibrl
    bag_name: ""
    # Splitting into several .mcap files (0 = never): by size and/or by recorded time span.
    max_bag_size_mb: 0.0
    max_bag_duration_s: 0.0
    # Chunk compression: zstd | lz4 | none. A chunk is written when it reaches chunk_size_kb
    # (uncompressed) or flush_period_s after the last write, whichever comes first: after a
    # SIGKILL at most flush_period_s of data is lost (smaller = less loss, worse compression).
    compression: zstd
    chunk_size_kb: 1024
    flush_period_s: 1.0
    # How often the graph is polled for new topics [s]; subscription queue depth per topic.
    discovery_period_s: 0.25
    qos_depth: 1000
    # use_sim_time: true stamps messages with /clock time instead of the system clock.
    use_sim_time: false
