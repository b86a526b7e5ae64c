# The thesis arena for tdlab/CollisionAvoidance-v0 (pixels; y grows downwards).
# Edit a copy and pass it as `env.map: path/to/your-map.yaml` (YAML or JSON).
arena: {width: 800, height: 600}
# Wall rectangles [x, y, width, height]: the outer walls, then the central block.
walls:
  - [200, 0, 600, 5]
  - [795, 0, 5, 600]
  - [0, 595, 800, 5]
  - [0, 200, 5, 600]
  - [200, 200, 400, 5]
  - [600, 200, 5, 200]
  - [200, 400, 400, 5]
  - [200, 210, 5, 190]
# The target zone [x, y, width, height]; reaching it ends the episode with +10.
target: [10, 10, 190, 190]
# The point the distance and angle observations refer to.
target_point: [60, 60]
# Start pose of the car's centre; heading in degrees, 0 = up, positive turns left.
start: {x: 700, y: 500, heading: 0}
car: {width: 35, height: 35}
