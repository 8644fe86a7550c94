"""The one owner of every index: state vectors, per-wheel rows, parameter vector, statuses.

No bare ``z[7]`` anywhere else: kernels and the simulator import these names.
"""

# Banded storage of the Hermite beam matrices: band[i, HALF + j - i] = A[i, j].
HALF = 3
BANDW = 2 * HALF + 1
# an LU factor's row: the band, then the coefficients of the two-row substitutions (kernels.band_lu)
LU_WIDTH = BANDW + 6

# Train vertical DOFs, eqs (1)-(10): car body, front bogie, rear bogie, wheels 1..4.
TV_UC = 0      # car body vertical (m, up)
TV_THC = 1     # car body pitch (rad, nose-down positive)
TV_UBF = 2     # front bogie vertical
TV_THBF = 3    # front bogie pitch
TV_UBR = 4     # rear bogie vertical
TV_THBR = 5    # rear bogie pitch
TV_W0 = 6      # wheel 1 vertical; wheel i at TV_W0 + i - 1
N_TRAIN_VERTICAL = 10
TRAIN_VERTICAL_NAMES = ("uc", "thc", "ubf", "thbf", "ubr", "thbr", "uw1", "uw2", "uw3", "uw4")

# Scalars of a running simulation.
S_T = 0           # time since brake application (s)
S_S = 1           # travel of the car body (m)
S_V = 2           # train speed (m/s)
S_A = 3           # train acceleration (m/s^2, negative when braking)
S_FR = 4          # running resistance (N)
S_VREF = 5        # speed at which the track matrices were last factorised (m/s)
S_STOP_T = 6      # braking time, once stopped (s)
S_STOP_S = 7      # braking distance, once stopped (m)
S_CUT_PASSED = 8  # 1 once v has passed the lock cut-off speed (informative)
S_STEPS = 9       # Newmark steps done
N_SCALARS = 10

# Per-wheel rows of the (N_WHEEL_ROWS, 4) array.
W_OMEGA = 0          # wheel angular speed (rad/s)
W_FC = 1             # contact force (N)
W_F = 2              # adhesion force (N, positive retarding)
W_CREEP = 3          # creep (-)
W_TB = 4             # applied brake torque (N m)
W_PEAK_FC = 5        # peak contact force so far (N)
W_LOCKED_TIME = 6    # total time locked (s)
W_LOCK_ONSET = 7     # time of the latest lock onset (s)
W_SLIDE_ONSET = 8    # onset of the wheel's first sustained lock (docs/physics.md section 4), else -1
W_LOCKED = 9         # 1 while locked
W_YR = 10            # rail displacement under the wheel (m)
W_UW = 11            # wheel vertical displacement (m)
W_SLIP = 12          # slip velocity v - Rw w (m/s)
W_TCMD = 13          # commanded brake torque (N m); the actuator turns it into W_TB
W_CREEP_EXCESS = 14  # integral of max(|creep| - allowance, 0) dt (s)
N_WHEEL_ROWS = 15

# Parameter vector of the kernels.
P_DT = 0
P_GAMMA = 1
P_BETA = 2
P_KH = 3
P_RW = 4
P_JW = 5
P_M = 6
P_C0 = 7
P_CV = 8
P_CA = 9
P_G = 10
P_MC = 11
P_MB = 12
P_MW = 13
P_H1 = 14
P_H2 = 15
P_H3 = 16
P_CG0 = 17          # G pi a b c11 / 4 at the reference load (N)
P_Q0 = 18           # reference load of P_CG0 (N)
P_VREG = 19         # creep regularisation speed (m/s)
P_VSTOP = 20        # stop speed (m/s)
P_VCUT = 21         # lock cut-off speed (m/s)
P_TOL = 22          # Hertz Newton tolerance (N)
P_MAXIT = 23        # Hertz Newton iteration limit
P_VTOL = 24         # longitudinal Newton tolerance (relative)
P_TRACK = 25        # 0 rigid, 1 MEM
P_FC_LIMIT = 26     # contact force beyond which the run is declared diverged (N)
P_LONG_IT = 27      # longitudinal Newton iteration limit (1: linearly implicit Euler)
P_REFACTOR = 28     # speed change that triggers a rebuild of the track matrices (m/s)
P_VMAX = 29         # speed beyond which the run is declared diverged (m/s)
P_HOLD = 30         # 1: run-in at constant speed (no brake, no longitudinal dynamics)
P_LAG = 31          # actuator lag per step: Tb += (Tcmd - Tb) * P_LAG  (1: no lag)
P_RATE = 32         # actuator torque rate limit (N m/s; 0: none)
P_CREEP_ALLOW = 33  # creep allowance of the excess-creep integral (-)
P_SLIDE_MIN = 34    # a lock counts as sliding once it has lasted this long above the cut-off (s)
N_PARAMS = 35

# Kernel return statuses.
ST_OK = 0
ST_STOPPED = 1
ST_DIVERGED = 2
ST_NO_CONVERGENCE = 3

# Longitudinal work rows (LW_*, 4) used inside the longitudinal solve.
LW_OMEGA = 0
LW_F = 1
LW_DFDV = 2
LW_DFDO = 3
LW_CG = 4
LW_R = 5
LW_J = 6
LW_LOCKED = 7
N_LW = 8
