# Two kr6_rail_close robots (the rail 0.58 m behind each end line, reaching over the
# table) facing each other, for `drake-tt rally`. Loaded by
# drake_tt.robot.world.load_scenario with Drake's typed YAML loading; the directives are
# Drake's own (pydrake.multibody.parsing.ProcessModelDirectives). Each robot's cell keeps
# what is the project's own (hitting volume, reach map, ready pose, gains); the world's
# models and where they stand are written here. A far robot plays in W turned half a turn
# about z, so the same cell serves both ends: its rail stands at the cell's base pose
# turned that way.
robots:
  - {name: a, cell: kr6_rail_close, end: near}
  - {name: b, cell: kr6_rail_close, end: far}
directives:
  - add_model: {name: table, file: "package://drake_tt_models/table.urdf"}
  - add_weld: {parent: world, child: "table::table"}
  # Robot a: the rail frame 0.58 m behind the near end line, 0.25 m below the surface.
  - add_frame:
      name: a_base
      X_PF: {base_frame: world, translation: [-1.95, 0.0, -0.25]}
  - add_model: {name: a_rail, file: "package://drake_tt_models/linear_axis.urdf"}
  - add_weld: {parent: a_base, child: "a_rail::rail"}
  - add_model: {name: a_arm, file: "package://drake_tt_models/kr6_arm.urdf"}
  - add_weld: {parent: "a_rail::carriage_top", child: "a_arm::base_link"}
  - add_model: {name: a_racket, file: "package://drake_tt_models/racket.urdf"}
  - add_weld: {parent: "a_arm::tool0", child: "a_racket::racket_handle"}
  # Robot b: the same, behind the far end line, turned to face -x.
  - add_frame:
      name: b_base
      X_PF:
        base_frame: world
        translation: [1.95, 0.0, -0.25]
        rotation: !Rpy {deg: [0.0, 0.0, 180.0]}
  - add_model: {name: b_rail, file: "package://drake_tt_models/linear_axis.urdf"}
  - add_weld: {parent: b_base, child: "b_rail::rail"}
  - add_model: {name: b_arm, file: "package://drake_tt_models/kr6_arm.urdf"}
  - add_weld: {parent: "b_rail::carriage_top", child: "b_arm::base_link"}
  - add_model: {name: b_racket, file: "package://drake_tt_models/racket.urdf"}
  - add_weld: {parent: "b_arm::tool0", child: "b_racket::racket_handle"}
