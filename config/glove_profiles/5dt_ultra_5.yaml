# 5DT Data Glove 5 Ultra-style glove: one flexion sensor per finger measuring the whole
# finger's bend (MCP + PIP + DIP), in radians after the glove driver; no abduction sensors.
# The mapping splits each finger's bend over the hand's MCP and PIP and holds the abductions.
glove_profile:
  name: dt5_ultra_5
  description: 5DT-style 5-sensor glove (one whole-finger flexion per finger).
  sensors:
    - {name: thumb, kind: flexion, finger: thumb, range: [-0.3, 2.6], default: 0.0}
    - {name: index, kind: flexion, finger: index, range: [-0.3, 3.6], default: 0.0}
    - {name: middle, kind: flexion, finger: middle, range: [-0.3, 3.6], default: 0.0}
    - {name: ring, kind: flexion, finger: ring, range: [-0.3, 3.6], default: 0.0}
    - {name: little, kind: flexion, finger: pinky, range: [-0.3, 3.6], default: 0.0}
  poses:
    flat: {prompt: 'Lay the hand flat, fingers together.', values: {}}
    fist:
      prompt: Make a firm fist.
      values: {thumb: 1.6, index: 3.0, middle: 3.0, ring: 2.9, little: 2.8}
    spread:
      prompt: Hand flat, fingers spread (this glove cannot sense the spread).
      values: {}
    thumb_opposition:
      prompt: Fingers straight, touch the base of the little finger with the thumb tip.
      values: {thumb: 1.0, little: 0.3}
    pinch:
      prompt: Pinch a small object between thumb tip and index tip.
      values: {thumb: 0.9, index: 1.6, middle: 0.6, ring: 0.6, little: 0.6}
    point:
      prompt: Point with the index finger, the other fingers curled.
      values: {thumb: 1.1, index: 0.0, middle: 3.0, ring: 2.9, little: 2.8}
  mapping:
    thumb_abd: {sensors: [thumb], weights: [0.15], offset_rad: 0.0}
    thumb_mcp: {sensors: [thumb], weights: [0.45], offset_rad: 0.0}
    thumb_pip: {sensors: [thumb], weights: [0.55], offset_rad: 0.0}
    index_abd: {sensors: [], weights: [], offset_rad: 0.0}
    index_mcp: {sensors: [index], weights: [0.45], offset_rad: 0.0}
    index_pip: {sensors: [index], weights: [0.5], offset_rad: 0.0}
    middle_abd: {sensors: [], weights: [], offset_rad: 0.0}
    middle_mcp: {sensors: [middle], weights: [0.45], offset_rad: 0.0}
    middle_pip: {sensors: [middle], weights: [0.5], offset_rad: 0.0}
    ring_abd: {sensors: [], weights: [], offset_rad: 0.0}
    ring_mcp: {sensors: [ring], weights: [0.45], offset_rad: 0.0}
    ring_pip: {sensors: [ring], weights: [0.5], offset_rad: 0.0}
