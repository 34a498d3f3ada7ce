# 5DT Data Glove 14 Ultra-style glove: two flexion sensors per finger ("near" = knuckle/MCP,
# "far" = middle joint/PIP) and four abductions, in radians after the glove driver.
# This file is the whole integration: sensors, ranges, poses and the glove -> hand mapping.
# Use it with:  glove_bridge --ros-args --params-file config/glove_bridge.yaml
#                 -p profile_file:=config/glove_profiles/5dt_ultra_14.yaml
glove_profile:
  name: dt5_ultra_14
  description: 5DT-style 14-sensor glove (near/far flexion per finger, 4 abductions).
  sensors:
    - {name: thumb_near, kind: flexion, finger: thumb, range: [-0.4, 1.8], default: 0.0}
    - {name: thumb_far, kind: flexion, finger: thumb, range: [-0.4, 1.8], default: 0.0}
    - {name: thumb_index_abd, kind: abduction, finger: thumb, range: [-0.3, 1.4], default: 0.3}
    - {name: index_near, kind: flexion, finger: index, range: [-0.4, 1.8], default: 0.0}
    - {name: index_far, kind: flexion, finger: index, range: [-0.3, 2.2], default: 0.0}
    - {name: index_middle_abd, kind: abduction, finger: index, range: [-0.3, 0.8], default: 0.05}
    - {name: middle_near, kind: flexion, finger: middle, range: [-0.4, 1.8], default: 0.0}
    - {name: middle_far, kind: flexion, finger: middle, range: [-0.3, 2.2], default: 0.0}
    - {name: middle_ring_abd, kind: abduction, finger: middle, range: [-0.3, 0.8], default: 0.05}
    - {name: ring_near, kind: flexion, finger: ring, range: [-0.4, 1.8], default: 0.0}
    - {name: ring_far, kind: flexion, finger: ring, range: [-0.3, 2.2], default: 0.0}
    - {name: ring_little_abd, kind: abduction, finger: ring, range: [-0.3, 0.9], default: 0.05}
    - {name: little_near, kind: flexion, finger: pinky, range: [-0.4, 1.8], default: 0.0}
    - {name: little_far, kind: flexion, finger: pinky, range: [-0.3, 2.2], default: 0.0}
  poses:
    flat: {prompt: 'Lay the hand flat, fingers together, thumb beside the index.', values: {}}
    fist:
      prompt: Make a firm fist with the thumb over the fingers.
      values: {thumb_near: 0.8, thumb_far: 0.9, thumb_index_abd: 0.1, index_near: 1.45,
               index_far: 1.65, index_middle_abd: 0.0, middle_near: 1.45, middle_far: 1.65,
               middle_ring_abd: 0.0, ring_near: 1.4, ring_far: 1.6, ring_little_abd: 0.0,
               little_near: 1.35, little_far: 1.55}
    spread:
      prompt: Hand flat, spread all fingers and the thumb.
      values: {thumb_index_abd: 1.0, index_middle_abd: 0.45, middle_ring_abd: 0.35,
               ring_little_abd: 0.5}
    thumb_opposition:
      prompt: Fingers straight, touch the base of the little finger with the thumb tip.
      values: {thumb_near: 0.5, thumb_far: 0.3, thumb_index_abd: 0.8, little_near: 0.4}
    pinch:
      prompt: Pinch a small object between thumb tip and index tip.
      values: {thumb_near: 0.45, thumb_far: 0.35, thumb_index_abd: 0.6, index_near: 0.75,
               index_far: 0.9, middle_near: 0.3, middle_far: 0.4, ring_near: 0.3, ring_far: 0.4,
               little_near: 0.3, little_far: 0.4}
    point:
      prompt: Point with the index finger, the other fingers curled.
      values: {thumb_near: 0.6, thumb_far: 0.5, thumb_index_abd: 0.2, middle_near: 1.4,
               middle_far: 1.6, ring_near: 1.4, ring_far: 1.6, little_near: 1.35,
               little_far: 1.55, index_middle_abd: 0.0, middle_ring_abd: 0.0}
  mapping:
    thumb_abd: {sensors: [thumb_index_abd], weights: [0.5], offset_rad: -0.15}
    thumb_mcp: {sensors: [thumb_near], weights: [1.0], offset_rad: 0.0}
    thumb_pip: {sensors: [thumb_far], weights: [1.0], offset_rad: 0.0}
    index_abd: {sensors: [index_middle_abd], weights: [0.8], offset_rad: -0.04}
    index_mcp: {sensors: [index_near], weights: [1.0], offset_rad: 0.0}
    index_pip: {sensors: [index_far], weights: [0.9], offset_rad: 0.0}
    middle_abd: {sensors: [], weights: [], offset_rad: 0.0}
    middle_mcp: {sensors: [middle_near], weights: [1.0], offset_rad: 0.0}
    middle_pip: {sensors: [middle_far], weights: [0.9], offset_rad: 0.0}
    ring_abd: {sensors: [middle_ring_abd, ring_little_abd], weights: [-0.7, -0.2],
               offset_rad: 0.045}
    ring_mcp: {sensors: [ring_near], weights: [1.0], offset_rad: 0.0}
    ring_pip: {sensors: [ring_far], weights: [0.9], offset_rad: 0.0}
