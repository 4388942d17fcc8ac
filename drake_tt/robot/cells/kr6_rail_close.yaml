# The kr6_rail cell's arm and linear axis standing closer to the table: the rail frame
# 0.58 m behind the end line (x = -1.95 m) instead of 0.83 m, so that the arm reaches over
# the table to x = -1.0 m and plays the short balls that drop below the playing surface
# before they leave the table. The distance is this project's choice, not a datasheet's:
# the plinth under the rail (0.35 m deep) stays 0.4 m clear of the table's end, and the
# reach map of the kr6 arm (the same file) says where over the table the arm can hit. The
# ball program keeps the blade 10 mm above the table at the hit; the stroke's independent
# check rejects strokes whose blade enters the table top on the way. Loaded by
# drake_tt.cell.load_cell with Drake's typed YAML loading.
name: kr6_rail_close
rail_model: linear_axis.urdf
rail_frame: rail
carriage_frame: carriage_top
arm_model: kr6_arm.urdf
racket_model: racket.urdf
table_model: table.urdf
base_frame: base_link
flange_frame: tool0
racket_handle_frame: racket_handle
racket_frame: racket
# The rail frame in W (m): 0.58 m behind the end line, 0.25 m below the playing surface.
base_position: [-1.95, 0.0, -0.25]
base_rpy_deg: [0.0, 0.0, 0.0]
pedestal_width: 0.35
pedestal_length: 2.5
# The kr6_rail cell's ready pose: the face centre 0.25 m further forward, at x = -1.40 m.
home_q: [0.0, -0.3532, -1.179, 1.6667, -2.2986, -1.5295, -0.5923]
# Where the racket meets the ball with the face towards +x (m, in W): from 0.48 m behind
# the end line to 0.37 m over the table; the reach map says which hits in it the arm plays.
hitting_volume:
  x: [-1.85, -1.0]
  y: [-1.5, 1.5]
  z: [0.0, 0.60]
retry_volumes:
  - {x: [-1.80, -1.10], y: [-1.4, 1.4], z: [0.05, 0.40]}
  - {x: [-1.70, -1.20], y: [-1.3, 1.3], z: [0.10, 0.35]}
reach_map: kr6_arm_reach.npz
max_racket_speed: 6.0
gains: {kp: 900.0, kd: 60.0, ki: 0.0}
