"""Layout of the float64 parameter/state vectors shared by every controller kind (numba and Python).

A controller is (kind, params (2, CP_SIZE), state (2, CS_SIZE)): one row per actuator
(0 front, 1 rear). Every kind keeps its normalised parameter estimates theta = estimate /
nominal at state[:, CS_THETA:CS_THETA + 3] (fixed at 1 for non-adaptive kinds), so loops
can record them without knowing the kind.
"""

from __future__ import annotations

KIND_PID = 0
KIND_BACKSTEPPING = 1  # adaptive when any adaptation gain is > 0

CP_SIZE = 96
CS_SIZE = 64

# ---- common parameters and state -----------------------------------------------------------
CP_DT = 0  # loop period [s]
CP_UMAX = 1  # command magnitude limit [V]
CP_LEAD = 31  # reference lead [s]: the law tracks x_r(t + lead) (Taylor from x, v, a, jerk); 0 = off
CS_INIT = 0  # 0 until the first tick has initialised the state
CS_THETA = 1  # 3 entries: theta_1..3 (f1, f2, f3 estimates / nominal)
CS_U_PREV = 4  # last command [V]; a loop overwrites it with what it sent (after supervisor, DAC)

# ---- PID + velocity feed-forward ---------------------------------------------------------------
PID_KP = 2  # [V/m]
PID_KI = 3  # [V/(m s)]
PID_KD = 4  # [V s/m]
PID_KFF = 5  # velocity feed-forward [V s/m]
PID_WD = 6  # derivative filter cut-off [rad/s]
PID_ALPHA = 7  # per-tick gain of that filter, 1 - exp(-w dt) (set by ControllerSpec.build)
PIDS_INTEG = 8  # integral of e [m s]
PIDS_EPREV = 9  # previous error [m]
PIDS_ED = 10  # filtered error derivative [m/s]

# ---- backstepping (paper Eq. 8-16, consistent derivation, see docs/simulation.md) ---------------
BS_K1 = 2  # [1/s]
BS_K2 = 3  # [1/s]
BS_K3 = 4  # [1/s]
BS_G1 = 5  # normalised adaptation gains gamma_i [1]: theta_i' = -gamma_i f_i,nom r_i z2 / P_s^2
BS_G2 = 6
BS_G3 = 7
BS_F1N = 8  # nominal f1 [Pa/m]
BS_F2N = 9  # nominal f2 [1/s]
BS_F3N = 10  # nominal f3 [Pa/(s V sqrt(Pa))]
BS_AREA = 11  # piston area A [m^2]
BS_MASS = 12  # moving mass M seen by the actuator [kg]
BS_PS = 13  # supply pressure [Pa]
BS_F0 = 14  # static load force [N]; NaN: taken from the first pressure reading
BS_LO = 15  # 3 entries: lower projection bounds of theta_1..3
BS_HI = 18  # 3 entries: upper projection bounds of theta_1..3
BS_WOBS = 21  # observer / differentiator bandwidth [rad/s]
BS_OBS = 22  # 0: model-free 2nd-order differentiator, 1: extended-state observer (velocity + load)
BS_DIST = 23  # 1: compensate the observed load force in phi2 (needs BS_OBS = 1)
BS_TAUV = 24  # valve time constant used for lag compensation [s]; 0: off
BS_WCF = 25  # command filter bandwidth for the valve-lag compensation [rad/s]
BS_DEADZONE = 26  # |z2| below this [Pa] does not adapt (noise floor)
BS_DESIRED = 27  # 1: flow term and regressor r1 use x_r' (desired compensation) instead of the estimate of x2
BS_ADAPT_VMIN = 28  # Eq. 16 adapts only while the reference's rms velocity (0.5 s window) exceeds this [m/s]

BSS_XH = 8  # observer position [m]
BSS_VH = 9  # observer velocity [m/s]
BSS_DH = 10  # observer disturbance acceleration [m/s^2]
BSS_F0 = 11  # static load force in use [N]
BSS_CF = 12  # command filter state (value)
BSS_CFD = 13  # command filter state (rate)
BSS_UD = 14  # last effective (valve-side) command u_d [V]
BSS_E = 15  # last e [m]
BSS_Z1 = 16  # last z1 [m/s]
BSS_Z2 = 17  # last z2 [Pa]
BSS_CORR = 18  # 3 entries: with the identifier on, the tracking law's corrections c_i (law uses theta_i c_i)
BSS_VR2 = 21  # reference velocity squared, low-passed over 0.5 s [m^2/s^2]
BSS_BIAS = 22  # adapted valve-command offset b^ [V] (the law sends u - b^): rejects a valve null bias

# ---- on-line identifier of f1, f2, f3 (rig_worker/controllers/identifier.py) ----
# Each filter is a direct-form-II-transposed IIR of order <= 3: 4 numerator then 3 denominator
# coefficients (a0 = 1), zero-padded.
ID_ON = 32  # 1: identifier on
ID_FILT_SIZE = 7
ID_F_DPL = 33  # s H(s) applied to the measured P_L -> y (the filtered dP_L/dt)
ID_F_PL = 40  # H(s) on the measured P_L -> phi_2
ID_F_DX = 47  # s H(s) G(s) on the measured position -> phi_1 (filtered velocity)
ID_F_Q = 54  # H(s) G(s) on the modelled valve flow term sqrt(P_s - sign(x_v) P_L) x_v -> phi_3
ID_F_SPOOL = 61  # ZOH model of the spool, command [V] -> opening [V equivalent]
ID_DELAY = 68  # nominal I/O delay [ticks] between the command and the valve
ID_FORGET = 69  # RLS forgetting factor per tick (1: none)
ID_P0 = 70  # initial covariance (normalised units)
ID_PMAX = 71  # bound on the covariance trace (no wind-up without excitation)
ID_WARMUP = 72  # ticks before the identifier updates (filter transients)
ID_SCALE = 73  # normalisation of y and phi [Pa/s]
ID_MIN_PHI1 = 74  # no update while |phi_1| (normalised filtered velocity) is below this (valve near null)
ID_FEED = 75  # 1: the law uses the identified theta (times its corrections); 0: the identifier only monitors
BS_GB = 76  # bias adaptation gain gamma_b [V^2]: b^' = -gamma_b f3,nom s z2 / P_s^2 - sigma b^ (0: off)
BS_SIGMA = 77  # leakage (sigma modification) of the bias estimate [1/s]
BS_BMAX = 78  # projection bound |b^| <= this [V]

# ---- PID + feed-forward extras (the industrial structure) ---------------------------------------
PID_KAFF = 79  # acceleration feed-forward [V s^2/m]
PID_KDP = 80  # load-pressure (delta-P) feedback [V/Pa] on the high-passed measured p_A - alpha p_B
PID_WDP = 81  # delta-P high-pass corner [rad/s] (the static load is not fed back)
PID_ALPHA_AREA = 82  # area ratio A_B / A_A of the load pressure p_A - alpha p_B [1]
PIDS_PLF = 11  # delta-P high-pass state: low-passed load pressure [Pa]

# ---- differential cylinder (backstepping) ----------------------------------------------------------
BS_ALPHA = 83  # area ratio A_B / A_A: the law's load pressure is x3 = p_A - alpha p_B [1]
BS_KSA = 84  # valve-flow weight of chamber A in s(u): V_t / (2 sqrt 2 V_A0) [1]
BS_KSB = 85  # ... of chamber B: alpha V_t / (2 sqrt 2 V_B0) [1]
BS_PT = 86  # tank (return) pressure [Pa]
BS_KI = 87  # integral action in the first step, z1 = x_r' + k1 e + k_i int(e) - x2 [1/s^2]
BSS_INT = 23  # int(e) [m s]

# ---- robustness on an untuned rig (backstepping): feedback filter and robust adaptation -----------
# A biquad (bilinear, direct form II transposed) on the measured load pressure the law feeds back
# (z2 and the acceleration in phi2'): a low-pass or a notch that keeps the lightly damped wheel-pan /
# structure mode (30-100 Hz) out of the pressure loop. b0 = 0 means off (the raw pressure is used).
BS_PF_B0 = 88  # 5 entries: b0, b1, b2, a1, a2 of the pressure feedback filter (a0 = 1)
BS_THSIGMA = 93  # sigma modification of Eq. 16: theta' = ... - sigma (theta - 1) [1/s]; 0: off
BS_THRATE = 94  # bound on |theta'| (normalised estimates) [1/s]; 0: unbounded
BSS_PF_Z = 60  # 2 entries: DF2T states of the pressure feedback filter [Pa]

IDS_Z = 24  # 5 filters x 3 DF2T states (order of ID_F_*)
IDS_UHIST = 39  # 9 entries: past commands [V], IDS_UHIST + d = command d + 1 ticks ago
IDS_P = 48  # 9 entries: RLS covariance, row-major 3 x 3
IDS_TICKS = 57  # ticks seen by the identifier
IDS_ERR = 58  # last normalised prediction error
IDS_SPOOL = 59  # modelled spool opening this tick [V equivalent]
