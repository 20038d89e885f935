# The demo cell rworld serves on a first run (skip it with `rworld serve --empty`):
# a robot on a table, a fixture with a part in it, a touch probe on the robot's flange.
version: 1
units: {length: mm, angle: deg}
worlds:
  demo:
    nodes:
      table:
        kind: object
        pose: {position: [0, 0, 0], quaternion: [0, 0, 0, 1]}
        mass: 120
        bounding_box: {center: [0, 0, 375], size: [1600, 1000, 750]}
      robot:
        kind: device
        parent: table
        affixment: rigid
        pose: {position: [-500, 0, 750], quaternion: [0, 0, 0, 1]}
      flange:
        kind: frame
        parent: robot
        affixment: rigid
        pose: {position: [450, 0, 600], euler: {sequence: xyz, angles: [180, 0, 0]}}
      probe:
        kind: sensor
        parent: flange
        affixment: rigid
        pose: {position: [0, 0, 120], quaternion: [0, 0, 0, 1]}
        sensor_type: touch
        box: {center: [0, 0, 0], size: [6, 6, 6]}
      fixture:
        kind: object
        parent: table
        affixment: rigid
        pose: {position: [300, 100, 750], euler: {sequence: xyz, angles: [0, 0, 15]}}
        mass: 8
        bounding_box: {center: [0, 0, 20], size: [300, 200, 40]}
        features:
          fixture-top: {kind: plane, nominal: {normal: [0, 0, 1], offset: -40}, tolerance: 0.02}
          fixture-front: {kind: plane, nominal: {normal: [-1, 0, 0], offset: -150}}
          fixture-side: {kind: plane, nominal: {normal: [0, -1, 0], offset: -100}}
          locating-pin: {kind: cylinder, nominal: {point: [-120, 70, 40], direction: [0, 0, 1], radius: 4}}
      fixture-origin:
        kind: frame
        parent: fixture
        affixment: rigid
        pose: {position: [-150, -100, 40], quaternion: [0, 0, 0, 1]}
      part:
        kind: object
        parent: fixture
        affixment: nonrigid
        pose: {position: [0, 0, 40], quaternion: [0, 0, 0, 1]}
        mass: 0.6
        bounding_box: {center: [0, 0, 15], size: [120, 80, 30]}
      grasp:
        kind: frame
        parent: part
        affixment: rigid
        pose: {position: [0, 0, 30], euler: {sequence: xyz, angles: [180, 0, 0]}}
