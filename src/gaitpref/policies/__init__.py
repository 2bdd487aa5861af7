"""What decides the joint targets: the gait controller (`controller`, its leg IK `leg_ik`), the
robot-format network and its checkpoints (`pupper`), each gait's action space
(`action_space`), the Policy interface (`base`) and the grid contract (`contract`). May import
`sim`, `task`, `robot` and `errors`."""
