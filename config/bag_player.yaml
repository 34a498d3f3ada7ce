# bag_player (dlr_hand_control): replays a bag with its recorded timing, publishing the recorded
# CDR bytes. See docs/bags.md.
#   bag_player bags/run1 --ros-args --params-file config/bag_player.yaml -p rate:=2.0
bag_player:
  ros__parameters:
    bag: ''                     # bag directory (the positional BAG argument overrides it)
    rate: 1.0                   # playback speed factor (> 0)
    loop: false                 # start over at the end (otherwise the node exits when done)
    start_offset: 0.0           # [s] of bag time skipped at the start
    topics: []                  # play only these; empty = all
    exclude_topics: []          # never play these
    remap: []                   # ['/from:=/to', ...]
    publish_clock: false        # publish /clock from bag time (a recorded /clock is then skipped)
    clock_rate_hz: 100.0        # [Hz, wall time] /clock rate
    delay_s: 0.5                # [s] wait before the first message (discovery)
    wait_for_subscribers: false # wait until every played topic has a subscriber ...
    wait_timeout_s: 10.0        # [s] ... but at most this long
    progress_period_s: 1.0      # [s] progress log period; 0 = off
    restamp: false              # move header stamps onto the playback clock (same offset, rate)
    # use_sim_time: true        # pace the replay by an external /clock (a lockstep hand_sim)
