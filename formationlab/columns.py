"""Column names shared by the engine, the results and the files (one source of truth)."""

#: Last axis of the engine log, and the columns after ``t, robot`` in trajectory.parquet.
LOG_COLUMNS: tuple[str, ...] = (
    "x", "y", "theta", "v", "omega", "F", "tau", "nu_x", "nu_y",
    "hx", "hy", "hvx", "hvy", "hx_d", "hy_d", "hvx_d", "hvy_d", "hax_d", "hay_d",
)  # fmt: skip

#: The formation-frame table: reference point position, velocity, acceleration, heading ψ,
#: ψ̇ and ψ̈, sampled at every physics step.
FRAME_COLUMNS: tuple[str, ...] = (
    "px", "py", "vx", "vy", "ax", "ay", "psi", "psi_dot", "psi_ddot",
)  # fmt: skip
