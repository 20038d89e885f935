# A second world for the fuzzer, next to the demo cell: a device with joints and a TCP
# (the demo robot has none), a tactile sensor and features of every kind.
version: 1
units: {length: m, angle: rad}
worlds:
  fuzz:
    nodes:
      bench:
        kind: object
        pose: {position: [0, 0, 0], quaternion: [0, 0, 0, 1]}
        mass: 10
        bounding_box: {center: [0, 0, 0.4], size: [1.0, 1.0, 0.8]}
        features:
          top: {kind: plane, nominal: {normal: [0, 0, 1], offset: -0.8}}
          edge: {kind: line, nominal: {point: [0.5, 0, 0.8], direction: [0, 1, 0]}}
          ball: {kind: sphere, nominal: {center: [0, 0, 0.85], radius: 0.01}}
          bore: {kind: cylinder, nominal: {point: [0.1, 0.1, 0.8], direction: [0, 0, 1], radius: 0.005}}
          ring: {kind: circle, nominal: {center: [0.2, 0.2, 0.8], normal: [0, 0, 1], radius: 0.02}}
          mark: {kind: point, nominal: {center: [0.3, 0.3, 0.8]}}
      arm:
        kind: device
        parent: bench
        pose: {position: [0, 0, 0.8], quaternion: [0, 0, 0, 1]}
        joints:
          - {name: j1, type: revolute, a: 0.5, limits: {position: [-3, 3]}}
          - {name: j2, type: revolute, a: 0.4, limits: {position: [-2, 2]}}
        tcps:
          - {name: tool, pose: [[1, 0, 0, 0.1], [0, 1, 0, 0], [0, 0, 1, 0], [0, 0, 0, 1]]}
        joint_values: [0.5, -0.5]
      skin:
        kind: sensor
        parent: bench
        pose: {position: [0, 0, 0.8], quaternion: [0, 0, 0, 1]}
        sensor_type: tactile
        box: {center: [0, 0, 0], size: [0.1, 0.1, 0.01]}
        cells: [4, 4]
      aux:
        kind: frame
        parent: bench
        pose: {position: [0.1, 0, 0.8], quaternion: [0, 0, 0, 1]}
