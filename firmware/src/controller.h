/*
 * controller.h - the reference controllers of the bench in portable C99, no OS calls:
 * P position loop + finite-control-set NMPSC with a self-tuning horizon (MPSC, NMPSC,
 * AAVE-NMPSC eqs 15-22 literally, and the aave-rising variant).
 *
 * The C twin of dsp_sim/controllers/controller.py, horizon.py and decode.py. Per period
 * (ctl_step): decode the sample (ideal: the true state; codes: encoder count and ADC
 * codes, exactly as dsp_sim/controllers/decode.py), omega* = Kp (theta* - theta), for each of the 8
 * switching states predict P Heun steps (eq. 9) of the unloaded model with v_dq at the
 * measured theta_e held, accumulate G = sum_j [lw (w - w*)^2 + li i_d^2] / (1 + j)
 * (eq. 14) with early exit once the partial cost reaches the best full cost (first
 * index wins ties), apply the argmin, update P with the horizon law.
 *
 * -DPMSM_NO_EARLY_EXIT evaluates every candidate over the whole horizon (8 P Heun steps,
 * the worst case, for timing measurements); the argmin is the same either way.
 *
 * All state lives in ctl_t (a firmware would keep one static instance).
 */
#ifndef PMSM_CONTROLLER_H
#define PMSM_CONTROLLER_H

#include "pmsm_types.h"

#ifndef PMSM_N2_MAX
#define PMSM_N2_MAX 1000          /* largest horizon N2 (sizes the 1/(1+j) table) */
#endif

enum ctl_kind { CTL_MPSC = 0, CTL_NMPSC = 1, CTL_AAVE = 2, CTL_AAVE_RISING = 3 };
enum ctl_law { CTL_LAW_FIXED = 0, CTL_LAW_AAVE = 1, CTL_LAW_AAVE_RISING = 2 };
enum ctl_sensing { CTL_SENSING_IDEAL = 0, CTL_SENSING_CODES = 1 };
/* speed estimator under codes sensing (docs/controllers.md, "Speed estimators") */
enum ctl_speed_est { CTL_SPEED_DIFFERENCE = 0, CTL_SPEED_WINDOW = 1, CTL_SPEED_LOWPASS = 2, CTL_SPEED_OBSERVER = 3 };
#define CTL_SPEED_WINDOW_MAX 64
/* drive protection (dsp_sim/controllers/protection.py, docs/protocol.md "Drive
   protection"): the fault code a check latches, the wire codes of drivers/protocol.py
   FAULT_* (protocol.h PFW_FAULT_*; 5, the bench trip, is the protocol's own) */
enum ctl_fault {
    CTL_FAULT_NONE = 0,
    CTL_FAULT_OVERCURRENT = 1,
    CTL_FAULT_NO_MOTION = 2,
    CTL_FAULT_UNDERVOLTAGE = 3,
    CTL_FAULT_OVERVOLTAGE = 4
};

/* Configuration in SI units (double): used once, by ctl_configure, never per period. */
typedef struct {
    int kind;                     /* enum ctl_kind */
    int32_t n2;                   /* max/fixed horizon N2, 1 ... PMSM_N2_MAX */
    double lambda_omega, lambda_i;
    double k1, k2, m;             /* AAVE law constants (paper: 0.05, 1, 2) */
    double kp;                    /* position gain, 1/s */
    double rs_ohm, ls_h, j_kgm2, b_nms, psi_m_wb;   /* the controller's model */
    int32_t pole_pairs;
    double ts_s;                  /* control period */
    int sensing;                  /* enum ctl_sensing */
    int32_t counts_per_rev;       /* encoder */
    int32_t adc_bits;             /* phase-current ADC, bipolar, code 2^(bits-1) = 0 A */
    double adc_fs_a;
    int speed_est;                /* enum ctl_speed_est */
    int32_t speed_window;         /* window: N periods, 1 ... CTL_SPEED_WINDOW_MAX */
    double speed_tau_s;           /* lowpass: time constant */
    double speed_bw_rad_s;        /* observer: both poles at exp(-bw Ts) */
    /* drive protection, checked on every sample before the controller (ctl_protect);
       a level of 0 turns its check off */
    double protect_overcurrent_a; /* over-current trip, 0 ... 1e4 A */
    double protect_no_motion_a;   /* no motion: a current above this, 0 ... 1e4 A, ... */
    int32_t protect_no_motion_periods;  /* ... the count unchanged: 1 ... 65535 samples */
    double protect_vdc_min_v;     /* DC-link under-voltage trip, 0 ... 6553 V */
    double protect_vdc_max_v;     /* DC-link over-voltage trip, 0 ... 6553 V */
} ctl_config_t;

/* One sample as it came off the wire (decoding is the controller's job). */
typedef struct {
    uint64_t theta_ref_f64;       /* REFERENCE: theta* (electrical rad), binary64 bits */
    uint64_t truth_f64[4];        /* TRUTH_*: theta_e, omega_e, i_d, i_q (ideal sensing) */
    int64_t count;                /* multi-turn encoder count (unwrapped by protocol.c) */
    uint16_t adc_a, adc_b;        /* SENSOR_CUR phase-current codes */
    uint16_t vdc_dv;              /* DC bus in 0.1 V */
} ctl_sample_t;

typedef struct {
    int32_t state;                /* chosen switching state 0 ... 7 */
    int32_t horizon;              /* P used for this decision */
    pm_cost cost;                 /* its cost (fixed build: per unit of G_b) */
} ctl_output_t;

typedef struct {
    ctl_config_t cfg;
    int law;                      /* enum ctl_law */
    int32_t n2;                   /* 1 for MPSC */
    int32_t p_init;
    /* per-period state */
    int32_t horizon;
    int have_prev;
    int64_t prev_count;
    pm_real prev_abs_err;
    uint32_t periods;
    /* speed estimator memory (dsp_sim/controllers/controller.py estimate_speed) */
    int64_t ring[CTL_SPEED_WINDOW_MAX];   /* window: the last counts */
    int32_t ring_next, ring_fill;
    pm_real w_est, th_est;        /* lowpass / observer estimate, observer angle */
    pm_real obs_l1, obs_l2;       /* observer gains (float builds) */
    /* drive protection: the levels in the units of the wire, turned into integers once
       (ctl_configure, in double, protection.py's formulas), so that both numerics trip
       in the same sample; the per-sample check is integer only */
    int32_t prot_half;            /* 2^(adc_bits - 1): the code of 0 A */
    int prot_oc_on, prot_still_on, prot_vmin_on, prot_vmax_on;
    int32_t prot_oc_codes;        /* floor(I_oc 2^(bits-1) / FS) */
    int32_t prot_still_codes;     /* floor(I_still 2^(bits-1) / FS) */
    int32_t prot_still_n;         /* samples without motion before the fault */
    int32_t prot_vmin_dv;         /* ceil(10 V_min) */
    int32_t prot_vmax_dv;         /* floor(10 V_max) */
    /* drive protection state (cleared by ctl_reset) */
    int fault;                    /* latched enum ctl_fault, 0 while running */
    int prot_have;                /* a sample since RESET (its count in prot_count) */
    int64_t prot_count;
    int32_t prot_still;           /* consecutive samples of current without motion */
#ifdef PMSM_FIXED
    /* speed estimators in per unit (Q) */
    int64_t th_est_q32;           /* observer angle, rad Q32 */
    int32_t lp_a;                 /* lowpass: Ts / (tau + Ts), Q */
    int32_t obs_l1_q28;           /* observer: 1 - z^2, Q28 */
    int32_t obs_l2_q24;           /* observer: (1 - z)^2 / (Ts w_b), pu per rad, Q24 */
    int64_t obs_wbts_q32;         /* w_b Ts, rad per pu of speed per period, Q32 */
    /* per-unit model: one Heun step of Ts (see controller.c) */
    int32_t a_rs;                 /* Rs Ts / Ls */
    int32_t b_w;                  /* w_b Ts */
    int32_t c_v;                  /* V_b Ts / (Ls I_b) */
    int32_t e_psi;                /* psi w_b Ts / (Ls I_b) */
    int32_t f_iq;                 /* 1.5 p^2 psi I_b Ts / (J w_b) */
    int32_t g_b;                  /* B Ts / J */
    int32_t lw, li;               /* lambda_omega, lambda_i (I_b / w_cost)^2 */
    int32_t w_cost_gain;          /* w_b / w_cost: speed error pu -> cost units */
    int32_t kp;                   /* Kp / w_b, per rad */
    int64_t k1_q16;               /* K1 w_b in Q16 */
    int32_t k2, m;                /* Q */
    int64_t theta_per_count_q32;  /* p 2 pi / CPR, rad Q32 per count */
    int32_t w_per_count;          /* p 2 pi / (CPR Ts w_b), pu per count of difference */
    int64_t amp_per_code_q32;     /* FS / (2^(bits-1) I_b) in Q32 */
    int64_t vdc_per_dv_q32;       /* 0.1 / V_b in Q32 */
    int64_t inv_wb_q32, inv_ib_q32;   /* 2^32 / w_b, 2^32 / I_b (TRUTH values) */
    pm_cost qj[PMSM_N2_MAX + 2];  /* 1 / (1 + j) */
#endif
} ctl_t;

/* Validate and load a configuration; 0 on success, else -1 and *why names the field. */
int ctl_configure(ctl_t *c, const ctl_config_t *cfg, const char **why);
/* why cfg would be refused (0: fine); cross = 0 checks each setting on its own range only,
   leaving the rules between settings to ctl_configure (a staged PARAM_SET, protocol.c) */
const char *ctl_check_config(const ctl_config_t *cfg, int cross);

/* Power-on / CONTROL RESET state: P = initial horizon, no previous count. */
void ctl_reset(ctl_t *c);

/* Drive protection of one complete sample, before ctl_step (docs/protocol.md "Drive
   protection", dsp_sim/controllers/protection.py): with no fault latched, run the checks
   (over-current, under-voltage, over-voltage, no motion, in that order) and latch the
   first that trips. Returns the latched fault (enum ctl_fault): while it is not 0 the
   drive answers V0 and does not run ctl_step, until ctl_reset (CONTROL RESET/COMMIT). */
int ctl_protect(ctl_t *c, const ctl_sample_t *s);

/* One control period; returns the chosen switching state (also in out->state). */
int32_t ctl_step(ctl_t *c, const ctl_sample_t *s, ctl_output_t *out);

/* Default configuration: the paper's AAVE settings and Table 1 motor, ideal sensing. */
void ctl_default_config(ctl_config_t *cfg);

/* Controller name <-> kind ("mpsc", "nmpsc", "aave", "aave-rising"); -1 if unknown. */
int ctl_kind_from_name(const char *name);
const char *ctl_kind_name(int kind);

#endif /* PMSM_CONTROLLER_H */
