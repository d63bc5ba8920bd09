"""The kernel's array layouts: every column index the engine, the simulator and the planner share.

The compiled engine sees arrays, not objects; this module is the one place that says what each
column of those arrays means. :mod:`formationlab.engine`, :mod:`formationlab.compiled`,
:mod:`formationlab.planning` and :mod:`formationlab.result` import the names below — no module
writes a literal column number.

Per-team parameters (``team_int (B, N_TEAM_INT)``, ``team_float (B, N_TEAM_FLOAT)``), switch
arrays (``sw_int (B, S, N_SW_INT)``, ``sw_float (B, S, N_SW_FLOAT)``), the per-team status the
kernel returns (``status (B, N_STATUS)``), the log's last axis (:data:`LOG_COLUMNS`) and the
formation-frame table's columns (:data:`FRAME_COLUMNS`).
"""

from __future__ import annotations

__all__ = [
    "FRAME_COLUMNS",
    "LOG_COLUMNS",
    "MAX_STATE",
    "N_FRAME",
    "N_LOG",
    "N_STATUS",
    "N_SW_FLOAT",
    "N_SW_INT",
    "N_TEAM_FLOAT",
    "N_TEAM_INT",
    "N_U",
]

#: Last axis of the engine log, and the columns after ``t, robot`` in trajectory.parquet.
LOG_COLUMNS: tuple[str, ...] = (
    "x", "y", "theta", "v", "omega", "F", "tau", "nu_x", "nu_y",
    "hx", "hy", "hvx", "hvy", "hx_d", "hy_d", "hvx_d", "hvy_d", "hax_d", "hay_d",
)  # fmt: skip
N_LOG = len(LOG_COLUMNS)
LOG_BODY = 0  # x, y, theta, v, omega (5 columns: the robot model's view of its state)
LOG_F = 5
LOG_TAU = 6
LOG_NU = 7  # nu_x, nu_y
LOG_HAND = 9  # hx, hy, hvx, hvy
LOG_DESIRED = 13  # hx_d, hy_d, hvx_d, hvy_d, hax_d, hay_d

#: The formation-frame table: reference point position, velocity, acceleration, heading ψ,
#: ψ̇ and ψ̈, sampled at every physics step.
FRAME_COLUMNS: tuple[str, ...] = (
    "px", "py", "vx", "vy", "ax", "ay", "psi", "psi_dot", "psi_ddot",
)  # fmt: skip
N_FRAME = len(FRAME_COLUMNS)
FR_PX = 0
FR_PY = 1
FR_VX = 2
FR_VY = 3
FR_AX = 4
FR_AY = 5
FR_PSI = 6
FR_PSI_DOT = 7
FR_PSI_DDOT = 8

#: Largest robot-model state the kernel's scratch arrays are sized for.
MAX_STATE = 8

#: A robot model's actuation output per robot: its two native inputs, the logged body force
#: and torque (N, N·m; what trajectory.parquet calls F and tau) and a saturation flag.
U_IN0 = 0
U_IN1 = 1
U_F = 2
U_TAU = 3
U_SATURATED = 4
N_U = 5

# team_int columns
TI_FEEDFORWARD = 0
TI_LAT_OWN = 1  # own-measurement latency in physics steps
TI_LAT_NBR = 2  # neighbour-data latency in physics steps
TI_SEQUENTIAL = 3
TI_SEED = 4
TI_FRAME = 5  # which frame table of the batch this team follows
TI_N_SWITCH = 6
TI_RESILIENT = 7  # 1: robots fail or join (formationlab.failures); the views below apply
TI_N_STAGES = 8  # formation stages per view: shapes row of view v, stage s is v * K + s
N_TEAM_INT = 9

# team_float columns
TF_LOSS = 0
TF_DIVERGENCE = 1
TF_NOISE = 2  # MAX_STATE columns: noise standard deviation per model state column
TF_REST = TF_NOISE + MAX_STATE  # MAX_STATE columns: 1 kept, 0 zeroed when a robot stops dead
TF_REFORM = TF_REST + MAX_STATE  # duration of the morph to a new view's slots [s]
TF_AVOID_DIST = TF_REFORM + 1  # disc gap below which a robot steers round a stopped one [m]
TF_AVOID_ACCEL = TF_REFORM + 2  # largest acceleration of that steering [m/s²]
N_TEAM_FLOAT = TF_REFORM + 3

# switch kinds
SW_TIME = 0
SW_NEAR = 1
SW_PAST = 2
# sw_int columns
SI_KIND = 0
SI_TARGET = 1
SI_NGEOM = 2
N_SW_INT = 3
# sw_float columns
SF_TIME = 0
SF_RADIUS = 1
SF_PX = 2
SF_PY = 3
SF_NX = 4
SF_NY = 5
SF_DURATION = 6
N_SW_FLOAT = 7

# status columns
ST_ROWS = 0
ST_DIVERGED = 1
ST_DIVERGED_AT = 2
ST_TICKS = 3
N_STATUS = 4

# roster columns (formationlab.failures): the physics step a robot appears at, the step it
# fails at, and how (RO_MODE: one of the MODE_* below)
RO_APPEAR = 0
RO_FAIL = 1
RO_MODE = 2
N_ROSTER = 3
MODE_NONE = 0
MODE_STOP = 1  # stops dead and stays, an obstacle
MODE_VANISH = 2  # leaves the world
