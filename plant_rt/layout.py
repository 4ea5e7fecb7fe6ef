"""Index constants of the flat arrays the numba kernels work on.

numba treats module-level integers as compile-time constants, so naming the
slots costs nothing in the hot loop and keeps ``state[S_IQ]`` readable.
"""

MAX_DELAY_PERIODS = 4
RING = MAX_DELAY_PERIODS + 1

# --- parameter vector (PlantConfig.as_array) ---
P_RS, P_LS, P_J, P_B, P_POLES, P_PSI = 0, 1, 2, 3, 4, 5
P_VDC, P_TS, P_SUBSTEPS = 6, 7, 8
P_CPR, P_ADC_BITS, P_ADC_FS, P_ADC_NOISE, P_ADC_OFFSET = 9, 10, 11, 12, 13
P_MAX_CURRENT, P_MAX_SPEED_E, P_LOCK_SPEED = 14, 15, 16
P_SAMPLE_DELAY, P_COMPUTE_DELAY, P_SEED = 17, 18, 19
#: injected plant faults (plant_rt/faults.py): their count, then MAX_FAULTS rows of FW
P_NFAULTS = 20
P_FAULT_ROWS = 21
MAX_FAULTS = 8
# one fault row: kind, trigger (kind, period, signal, level, edge, hysteresis, the fault
# it follows, its delay), duration, and three parameters of the fault
F_KIND, F_TRIG, F_T_PERIOD, F_T_SIGNAL, F_T_LEVEL, F_T_EDGE, F_T_HYST = 0, 1, 2, 3, 4, 5, 6
F_T_AFTER, F_T_DELAY, F_DURATION, F_A, F_B, F_C = 7, 8, 9, 10, 11, 12
FW = 13
#: the encoder's zero offset within one count (EncoderParams.zero_offset_counts), after
#: the fault rows so that no earlier slot moved
P_ENC_OFFSET = P_FAULT_ROWS + MAX_FAULTS * FW
NP = P_ENC_OFFSET + 1

# --- one sensor sample (what the controller can see, before its own decoding) ---
M_THETA_E, M_OMEGA_E, M_ID, M_IQ = 0, 1, 2, 3      # true values (ideal sensing)
M_ENC_COUNT, M_ADC_A, M_ADC_B = 4, 5, 6           # raw counts (realistic sensing)
M_VDC = 7                                         # DC-bus voltage, V
NM = 8

# --- plant state vector ---
S_ID, S_IQ, S_OMEGA_E, S_THETA_E = 0, 1, 2, 3     # A, A, electrical rad/s, electrical rad
S_TIME, S_PERIOD, S_TRIP, S_APPLIED = 4, 5, 6, 7
S_ACT_RING = 8                                    # RING switching states (compute delay)
S_SENSE_RING = S_ACT_RING + RING                  # RING samples of NM values (sample delay)
#: fault state: the bit mask of the faults active in the current period, the extra load
#: torque they apply (N·m), then per fault its onset and end period (−1: not yet), the
#: trigger's arming, and values held at the onset (a stuck sensor's reading)
S_FAULT_MASK = S_SENSE_RING + RING * NM
S_FAULT_LOAD = S_FAULT_MASK + 1
S_FAULTS = S_FAULT_MASK + 2
SF_ONSET, SF_END, SF_ARMED, SF_HELD_A, SF_HELD_B = 0, 1, 2, 3, 4
FSW = 5
NS = S_FAULTS + MAX_FAULTS * FSW

# --- trip codes ---
TRIP_NONE, TRIP_OVERCURRENT, TRIP_OVERSPEED, TRIP_NONFINITE = 0, 1, 2, 3
TRIP_REASONS = {
    TRIP_OVERCURRENT: "over-current: |i_dq| exceeded ProtectionParams.max_current_a",
    TRIP_OVERSPEED: "over-speed: |ω_m| exceeded ProtectionParams.max_speed_rpm",
    TRIP_NONFINITE: "numerical blow-up: the state became NaN/inf",
}
