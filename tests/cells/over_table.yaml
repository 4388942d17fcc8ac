# A test cell whose hitting volume lies over the table: the default KR 6 moved 0.35 m
# towards the table (x), its hitting volume low over our end of the table top
# (x = -1.37 is the end line). A ball program that ignores the table puts the blade
# into the table top here; tests check that it keeps the blade clear or fails honestly.
name: kr6_over_table
arm_model: kr6_arm.urdf
racket_model: racket.urdf
table_model: table.urdf
base_frame: base_link
flange_frame: tool0
racket_handle_frame: racket_handle
racket_frame: racket
base_position: [-1.85, 0.0, -0.25]
base_rpy_deg: [0.0, 0.0, 0.0]
pedestal_width: 0.35
home_q: [-0.3532, -1.179, 1.6667, -2.2986, -1.5295, -0.5923]
hitting_volume:
  x: [-1.35, -1.10]
  y: [-0.55, 0.55]
  z: [0.0, 0.10]
retry_volumes:
  - {x: [-1.32, -1.12], y: [-0.45, 0.45], z: [0.02, 0.09]}
reach_map: kr6_arm_reach.npz
max_racket_speed: 6.0
gains: {kp: 900.0, kd: 60.0, ki: 0.0}
