# CyberGlove-style 22-sensor glove (CyberGlove II/III layout), values in radians after the glove
# driver. Ranges are what the driver can physically report; a frame with any value outside its
# sensor's range is rejected by glove_bridge. Defaults are the flat hand.
#
# Sign conventions: flexion > 0 bends the finger towards the palm; thumb_rotation > 0 rolls the
# thumb across the palm; abduction > 0 spreads the two neighbouring fingers apart.
# The glove -> hand mapping for this glove lives in config/glove_bridge.yaml
# (mapping.cyberglove_22.*), where it is tuned.
glove_profile:
  name: cyberglove_22
  description: >-
    22 sensors: thumb roll, MCP, IP and abduction; MCP, PIP, DIP flexion of index, middle, ring
    and pinky; the three abductions between the fingers; palm arch; wrist flexion and abduction.
  sensors:
    - {name: thumb_rotation, kind: rotation, finger: thumb, range: [-0.5, 1.6], default: 0.0}
    - {name: thumb_mcp, kind: flexion, finger: thumb, range: [-0.5, 1.6], default: 0.0}
    - {name: thumb_ip, kind: flexion, finger: thumb, range: [-0.6, 1.8], default: 0.0}
    - {name: thumb_abduction, kind: abduction, finger: thumb, range: [-0.4, 1.4], default: 0.3}
    - {name: index_mcp, kind: flexion, finger: index, range: [-0.6, 1.9], default: 0.0}
    - {name: index_pip, kind: flexion, finger: index, range: [-0.3, 2.2], default: 0.0}
    - {name: index_dip, kind: flexion, finger: index, range: [-0.3, 1.7], default: 0.0}
    - {name: middle_mcp, kind: flexion, finger: middle, range: [-0.6, 1.9], default: 0.0}
    - {name: middle_pip, kind: flexion, finger: middle, range: [-0.3, 2.2], default: 0.0}
    - {name: middle_dip, kind: flexion, finger: middle, range: [-0.3, 1.7], default: 0.0}
    - {name: ring_mcp, kind: flexion, finger: ring, range: [-0.6, 1.9], default: 0.0}
    - {name: ring_pip, kind: flexion, finger: ring, range: [-0.3, 2.2], default: 0.0}
    - {name: ring_dip, kind: flexion, finger: ring, range: [-0.3, 1.7], default: 0.0}
    - {name: pinky_mcp, kind: flexion, finger: pinky, range: [-0.6, 1.9], default: 0.0}
    - {name: pinky_pip, kind: flexion, finger: pinky, range: [-0.3, 2.2], default: 0.0}
    - {name: pinky_dip, kind: flexion, finger: pinky, range: [-0.3, 1.7], default: 0.0}
    - {name: index_middle_abduction, kind: abduction, finger: index, range: [-0.3, 0.8],
       default: 0.05}
    - {name: middle_ring_abduction, kind: abduction, finger: middle, range: [-0.3, 0.8],
       default: 0.05}
    - {name: ring_pinky_abduction, kind: abduction, finger: ring, range: [-0.3, 0.9],
       default: 0.05}
    - {name: palm_arch, kind: other, finger: palm, range: [-0.3, 1.2], default: 0.0}
    - {name: wrist_flexion, kind: other, finger: wrist, range: [-1.6, 1.6], default: 0.0}
    - {name: wrist_abduction, kind: other, finger: wrist, range: [-0.8, 0.8], default: 0.0}
  poses:
    flat:
      prompt: Lay the hand flat on the table, fingers together, thumb beside the index.
      values: {}
    fist:
      prompt: Make a firm fist with the thumb wrapped over the middle phalanges.
      values:
        thumb_rotation: 0.6
        thumb_mcp: 0.8
        thumb_ip: 0.9
        thumb_abduction: 0.1
        index_mcp: 1.45
        index_pip: 1.65
        index_dip: 1.0
        middle_mcp: 1.45
        middle_pip: 1.65
        middle_dip: 1.0
        ring_mcp: 1.4
        ring_pip: 1.6
        ring_dip: 0.95
        pinky_mcp: 1.35
        pinky_pip: 1.55
        pinky_dip: 0.9
        index_middle_abduction: 0.0
        middle_ring_abduction: 0.0
        ring_pinky_abduction: 0.0
        palm_arch: 0.4
    spread:
      prompt: Hand flat, spread all fingers and the thumb as far as is comfortable.
      values:
        thumb_abduction: 1.0
        index_mcp: -0.05
        middle_mcp: -0.05
        ring_mcp: -0.05
        pinky_mcp: -0.05
        index_middle_abduction: 0.45
        middle_ring_abduction: 0.35
        ring_pinky_abduction: 0.5
    thumb_opposition:
      prompt: Fingers straight, touch the base of the little finger with the thumb tip.
      values:
        thumb_rotation: 1.2
        thumb_mcp: 0.5
        thumb_ip: 0.3
        thumb_abduction: 0.8
        pinky_mcp: 0.4
        palm_arch: 0.6
    pinch:
      prompt: Pinch a small object between thumb tip and index tip.
      values:
        thumb_rotation: 0.8
        thumb_mcp: 0.45
        thumb_ip: 0.35
        thumb_abduction: 0.6
        index_mcp: 0.75
        index_pip: 0.9
        index_dip: 0.45
        middle_mcp: 0.3
        middle_pip: 0.4
        ring_mcp: 0.3
        ring_pip: 0.4
        pinky_mcp: 0.3
        pinky_pip: 0.4
        palm_arch: 0.2
    point:
      prompt: Point with the index finger, the other fingers curled, thumb over them.
      values:
        thumb_rotation: 0.7
        thumb_mcp: 0.6
        thumb_ip: 0.5
        thumb_abduction: 0.2
        middle_mcp: 1.4
        middle_pip: 1.6
        middle_dip: 1.0
        ring_mcp: 1.4
        ring_pip: 1.6
        ring_dip: 0.95
        pinky_mcp: 1.35
        pinky_pip: 1.55
        pinky_dip: 0.9
        index_middle_abduction: 0.0
        middle_ring_abduction: 0.0
        palm_arch: 0.3
