"""Index constants of the controller's flat parameter, state and output arrays.

The simulated DSP build keeps its whole state in one small float64 array, as a
firmware would in a static struct, so the same step function serves the
``model`` target (called inside a numba loop) and a separate DSP process.
"""

# --- controller parameter vector (ControllerParams.as_array) ---
C_RS, C_LS, C_J, C_B, C_POLES, C_PSI = 0, 1, 2, 3, 4, 5   # model parameters
C_TS, C_LAMBDA_OMEGA, C_LAMBDA_I = 6, 7, 8
C_N2, C_K1, C_K2, C_M, C_KP = 9, 10, 11, 12, 13
C_LAW = 14                                   # LAW_* below
C_SENSING = 15                               # SENSING_* below
C_CPR, C_ADC_BITS, C_ADC_FS = 16, 17, 18     # for decoding raw codes, as firmware does
C_P_INIT = 19
C_SPEED_EST, C_SPEED_N, C_SPEED_TAU, C_SPEED_BW = 20, 21, 22, 23   # speed estimator
C_PROT_OC_A, C_PROT_STILL_A, C_PROT_STILL_N = 24, 25, 26       # drive protection
C_PROT_VDC_MIN_V, C_PROT_VDC_MAX_V = 27, 28                   # (0: that check off)
NC = 29

LAW_FIXED, LAW_AAVE, LAW_AAVE_RISING = 0, 1, 2
SENSING_IDEAL, SENSING_CODES = 0, 1
SPEED_DIFFERENCE, SPEED_WINDOW, SPEED_LOWPASS, SPEED_OBSERVER = 0, 1, 2, 3
SPEED_WINDOW_MAX = 64

# --- controller state vector ---
X_HORIZON, X_PREV_COUNT, X_HAVE_PREV, X_PREV_ABS_ERR, X_PERIOD = 0, 1, 2, 3, 4
#: speed estimator memory: ω estimate (low-pass, observer), observer angle, the window's
#: ring of the last SPEED_WINDOW_MAX counts (X_RING + i), its next slot and its fill
X_W_EST, X_TH_EST, X_RING_NEXT, X_RING_FILL = 5, 6, 7, 8
X_RING = 9
#: drive protection (dsp_sim/controllers/protection.py): the latched fault code, the
#: count of the last sample, whether there was one, periods of current without motion
X_FAULT = X_RING + SPEED_WINDOW_MAX
X_PROT_COUNT, X_PROT_HAVE, X_PROT_STILL = X_FAULT + 1, X_FAULT + 2, X_FAULT + 3
NX = X_FAULT + 4

# --- per-period output vector ---
O_STATE, O_HORIZON, O_OMEGA_REF, O_THETA, O_OMEGA, O_ID, O_IQ, O_COST, O_SPEED_ERR = range(9)
O_FAULT = 9                  # the fault code (drivers.protocol FAULT_*), 0 while running
NO = 10
