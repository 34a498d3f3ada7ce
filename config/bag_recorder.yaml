# bag_recorder (dlr_hand_control): records topics into a rosbag2 bag (MCAP storage, zstd chunks)
# without deserialising them. See docs/bags.md.
#   bag_recorder --ros-args --params-file config/bag_recorder.yaml -p output:=bags/run1
bag_recorder:
  ros__parameters:
    output: ''                  # bag directory to create; '' = <bags_dir>/<name>-<YYYYmmdd-HHMMSS>
    name: hand                  # name prefix of the default target
    bags_dir: bags              # directory of default targets
    topics: []                  # record exactly these topics; empty = prefixes + include_topics
    include_prefixes: ['/hand', '/glove']   # every topic under these namespaces
    include_topics: ['/diagnostics', '/clock']
    exclude_topics: []          # never record these
    discovery_period_s: 0.5     # [s] topic discovery (get_topic_names_and_types) period
    compression: zstd           # chunk compression: zstd | none (rosbags offers only zstd)
    chunk_max_bytes: 1048576    # [B] close a chunk at this uncompressed size (<= 1 MiB, rosbags)
    chunk_max_age_s: 0.5        # [s] close a chunk when its first message is this old
    split_max_bytes: 0          # [B] start a new .mcap file at this size; 0 = never
    split_max_duration_s: 0.0   # [s] start a new .mcap file after this long; 0 = never
    fsync: true                 # fsync every closed chunk (survives power loss, not only SIGKILL)
    queue_depth: 10000          # subscription history depth: a reader that is not taken in time drops
                                # its oldest samples silently (no message_lost event); 10000 covers a
                                # 2.5 s recorder stall at the demo's 4000 commands/s (1000 lost 66 steps
                                # under a CPU hog); memory is allocated as used (RSS unchanged)
    diagnostics_rate_hz: 1.0    # [Hz] /diagnostics status rate
    max_duration_s: 0.0         # [s] stop and finalise after this long; 0 = until SIGINT/SIGTERM
