/*
 * controller.c - see controller.h. Two numeric kernels behind one API:
 *
 *   floating point: the formulas of hil/controllers (controller.py, horizon.py, decode.py,
 *     plant_rt/motor.py derivs_dq, inverter.py, transforms.py) in SI units, written
 *     with the same operation order, so that the binary64 build rounds exactly as the
 *     Python reference does;
 *   PMSM_FIXED: the same algorithm in per unit (bases in pmsm_types.h), IQmath style.
 *     The prediction model is rewritten with Ts folded into the coefficients,
 *     x' = x/base, one Heun step:
 *
 *       k_d = -a i_d + b w i_q + c v_d                      a = Rs Ts / Ls
 *       k_q = -a i_q - b w i_d - e w + c v_q                b = w_b Ts
 *       k_w =  f i_q - g w                                  c = V_b Ts / (Ls I_b)
 *       x_p = x + k(x),  x+ = x + (k(x) + k(x_p)) / 2       e = psi w_b Ts / (Ls I_b)
 *                                                           f = 1.5 p^2 psi I_b Ts / (J w_b)
 *                                                           g = B Ts / J
 *     which is eq. 9 exactly (Ts h(x) = k(x) in per unit).
 */
#include "controller.h"
#include "pmsm_math.h"

#ifndef PMSM_FIXED
#include <math.h>
#endif

/* ---------------------------------------------------------------------------------- */
/* shared                                                                              */

static const char *const kind_names[4] = {"mpsc", "nmpsc", "aave", "aave-rising"};

static int str_eq(const char *a, const char *b)
{
    while (*a && *a == *b) {
        a++;
        b++;
    }
    return *a == *b;
}

int ctl_kind_from_name(const char *name)
{
    int k;
    for (k = 0; k < 4; k++)
        if (str_eq(name, kind_names[k]))
            return k;
    return -1;
}

const char *ctl_kind_name(int kind)
{
    return (kind >= 0 && kind < 4) ? kind_names[kind] : "?";
}

void ctl_default_config(ctl_config_t *cfg)
{
    cfg->kind = CTL_AAVE;
    cfg->n2 = 100;
    cfg->lambda_omega = 1.0;
    cfg->lambda_i = 0.5;
    cfg->k1 = 0.05;
    cfg->k2 = 1.0;
    cfg->m = 2.0;
    cfg->kp = 300.0;
    cfg->rs_ohm = 2.875;
    cfg->ls_h = 0.835e-3;
    cfg->j_kgm2 = 0.0008;
    cfg->b_nms = 0.0008;
    cfg->psi_m_wb = 0.175;
    cfg->pole_pairs = 4;
    cfg->ts_s = 1e-4;
    cfg->sensing = CTL_SENSING_IDEAL;
    cfg->counts_per_rev = 10000;
    cfg->adc_bits = 12;
    cfg->adc_fs_a = 50.0;
    cfg->speed_est = CTL_SPEED_DIFFERENCE;
    cfg->speed_window = 4;
    cfg->speed_tau_s = 1e-3;
    cfg->speed_bw_rad_s = 1000.0;
    cfg->protect_overcurrent_a = 0.0;     /* protection off by default: the paper's */
    cfg->protect_no_motion_a = 0.0;       /* experiments run as published            */
    cfg->protect_no_motion_periods = 20;
    cfg->protect_vdc_min_v = 0.0;
    cfg->protect_vdc_max_v = 0.0;
}

/* the ranges of dsp_sim/controllers/settings.py ControllerParams and plant_rt/params.py;
   cross: also the rules between settings (lambda_omega = lambda_i = 0) */
static const char *check_config(const ctl_config_t *g, int cross)
{
    if (g->kind < 0 || g->kind > 3)
        return "controller must be one of mpsc, nmpsc, aave, aave-rising";
    if (g->n2 < 1 || g->n2 > PMSM_N2_MAX)
        return "n2 must be an integer 1 ... PMSM_N2_MAX (1000)";
    if (!(g->lambda_omega >= 0.0) || !(g->lambda_i >= 0.0))
        return "lambda-omega and lambda-i must be >= 0";
    if (cross && g->lambda_omega == 0.0 && g->lambda_i == 0.0)
        return "lambda-omega and lambda-i are both 0: the cost would not depend on the vector";
    if (!(g->k1 >= 0.0) || !(g->k2 == g->k2) || !(g->m == g->m))
        return "k1 must be >= 0, k2 and m finite";
    if (!(g->kp > 0.0))
        return "kp must be > 0 (1/s)";
    if (!(g->rs_ohm > 0.0) || !(g->ls_h > 0.0) || !(g->j_kgm2 > 0.0) || !(g->psi_m_wb > 0.0))
        return "rs, ls, j and psi must be > 0";
    if (!(g->b_nms >= 0.0))
        return "b must be >= 0";
    if (g->pole_pairs < 1 || g->pole_pairs > 64)
        return "p (pole pairs) must be an integer 1 ... 64";
    if (!(g->ts_s > 0.0 && g->ts_s <= 0.1))
        return "ts must be > 0 and <= 0.1 s";
    if (g->sensing != CTL_SENSING_IDEAL && g->sensing != CTL_SENSING_CODES)
        return "sensing must be ideal or codes";
    if (g->counts_per_rev < 4 || g->counts_per_rev > (1L << 30))
        return "cpr must be an integer 4 ... 2^30";
    if (g->adc_bits < 2 || g->adc_bits > 16)
        return "adc-bits must be an integer 2 ... 16";
    if (!(g->adc_fs_a > 0.0))
        return "adc-fs must be > 0 (A)";
    if (g->speed_est < CTL_SPEED_DIFFERENCE || g->speed_est > CTL_SPEED_OBSERVER)
        return "speed-estimator must be difference, window, lowpass or observer";
    if (g->speed_window < 1 || g->speed_window > CTL_SPEED_WINDOW_MAX)
        return "speed-window must be an integer 1 ... 64";
    if (!(g->speed_tau_s > 0.0 && g->speed_tau_s <= 1.0))
        return "speed-tau must be > 0 and <= 1 s";
    if (!(g->speed_bw_rad_s > 0.0 && g->speed_bw_rad_s <= 1e5))
        return "speed-bw must be > 0 and <= 100000 rad/s";
    if (!(g->protect_overcurrent_a >= 0.0 && g->protect_overcurrent_a <= 1e4))
        return "oc-trip must be >= 0 and <= 10000 A (0: off)";
    if (!(g->protect_no_motion_a >= 0.0 && g->protect_no_motion_a <= 1e4))
        return "still-current must be >= 0 and <= 10000 A (0: off)";
    if (g->protect_no_motion_periods < 1 || g->protect_no_motion_periods > 65535)
        return "still-periods must be an integer 1 ... 65535";
    if (!(g->protect_vdc_min_v >= 0.0 && g->protect_vdc_min_v <= 6553.0)
        || !(g->protect_vdc_max_v >= 0.0 && g->protect_vdc_max_v <= 6553.0))
        return "vdc-min and vdc-max must be >= 0 and <= 6553 V (0: off)";
    return 0;
}

static int32_t clamp_horizon_int(int32_t p, int32_t n2)
{
    if (p <= 1)
        return 1;
    if (p > n2)
        return n2;
    return p;
}

void ctl_reset(ctl_t *c)
{
    int k;
    c->horizon = c->p_init;
    c->have_prev = 0;
    c->prev_count = 0;
    c->prev_abs_err = 0;
    c->periods = 0;
    for (k = 0; k < CTL_SPEED_WINDOW_MAX; k++)
        c->ring[k] = 0;
    c->ring_next = 0;
    c->ring_fill = 0;
    c->w_est = 0;
    c->th_est = 0;
    c->fault = CTL_FAULT_NONE;
    c->prot_have = 0;
    c->prot_count = 0;
    c->prot_still = 0;
}

/* ---------------------------------------------------------------------------------- */
/* drive protection (dsp_sim/controllers/protection.py)                                */

/* floor(v) and ceil(v) of a v >= 0 in double without the maths library (the fixed build
   links none), saturated at INT32_MAX: a level no 16-bit code or vdc_dv reaches */
static int32_t floor_level(double v)
{
    if (!(v < 2147483647.0))
        return INT32_MAX;
    return v > 0.0 ? (int32_t)v : 0;
}

static int32_t ceil_level(double v)
{
    int32_t t;
    if (!(v < 2147483647.0))
        return INT32_MAX;
    if (!(v > 0.0))
        return 0;
    t = (int32_t)v;                      /* truncation = floor for v >= 0 */
    return (double)t < v ? t + 1 : t;
}

/* the levels of protection.py in wire units, once per configuration: a current level in
   ADC code steps from 0 A, floor(I * 2^(bits-1) / FS) (left to right, as
   current_codes_level), the DC-link levels ceil(10 V_min) and floor(10 V_max) in 0.1 V */
static void configure_protection(ctl_t *c)
{
    const ctl_config_t *g = &c->cfg;
    double half = (double)((int32_t)1 << (g->adc_bits - 1));
    c->prot_half = (int32_t)1 << (g->adc_bits - 1);
    c->prot_oc_on = g->protect_overcurrent_a > 0.0;
    c->prot_oc_codes = floor_level(g->protect_overcurrent_a * half / g->adc_fs_a);
    c->prot_still_on = g->protect_no_motion_a > 0.0;
    c->prot_still_codes = floor_level(g->protect_no_motion_a * half / g->adc_fs_a);
    c->prot_still_n = g->protect_no_motion_periods;
    c->prot_vmin_on = g->protect_vdc_min_v > 0.0;
    c->prot_vmin_dv = ceil_level(g->protect_vdc_min_v * 10.0);
    c->prot_vmax_on = g->protect_vdc_max_v > 0.0;
    c->prot_vmax_dv = floor_level(g->protect_vdc_max_v * 10.0);
}

static int32_t abs32(int32_t v)
{
    return v < 0 ? -v : v;
}

int ctl_protect(ctl_t *c, const ctl_sample_t *s)
{
    int32_t ca, cb, i_codes;
    if (c->fault != CTL_FAULT_NONE)
        return c->fault;
    /* the over-current quantity: max(|c_a|, |c_b|, |c_a + c_b|), c = code - 2^(bits-1)
       (phase c from a + b + c = 0); |c| <= 2^16, no overflow */
    ca = (int32_t)s->adc_a - c->prot_half;
    cb = (int32_t)s->adc_b - c->prot_half;
    i_codes = abs32(ca);
    if (abs32(cb) > i_codes)
        i_codes = abs32(cb);
    if (abs32(ca + cb) > i_codes)
        i_codes = abs32(ca + cb);
    /* checked in this order, the first that trips gives the code; these three return
       before the no-motion memory below is updated (as protection.py) */
    if (c->prot_oc_on && i_codes > c->prot_oc_codes)
        return c->fault = CTL_FAULT_OVERCURRENT;
    if (c->prot_vmin_on && (int32_t)s->vdc_dv < c->prot_vmin_dv)
        return c->fault = CTL_FAULT_UNDERVOLTAGE;
    if (c->prot_vmax_on && (int32_t)s->vdc_dv > c->prot_vmax_dv)
        return c->fault = CTL_FAULT_OVERVOLTAGE;
    /* no motion (encoder lost, rotor locked): current above the level while the
       multi-turn count equals the previous sample's, for prot_still_n samples */
    if (c->prot_still_on) {
        if (c->prot_have && s->count == c->prot_count && i_codes > c->prot_still_codes)
            c->prot_still++;
        else
            c->prot_still = 0;
    }
    c->prot_count = s->count;            /* whether or not that check is on */
    c->prot_have = 1;
    if (c->prot_still_on && c->prot_still >= c->prot_still_n)
        return c->fault = CTL_FAULT_NO_MOTION;
    return CTL_FAULT_NONE;
}

static const char *configure_numeric(ctl_t *c);

const char *ctl_check_config(const ctl_config_t *cfg, int cross)
{
    return check_config(cfg, cross);
}

int ctl_configure(ctl_t *c, const ctl_config_t *cfg, const char **why)
{
    const char *err = check_config(cfg, 1);
    if (!err) {
        c->cfg = *cfg;
        c->law = cfg->kind == CTL_AAVE ? CTL_LAW_AAVE
               : cfg->kind == CTL_AAVE_RISING ? CTL_LAW_AAVE_RISING : CTL_LAW_FIXED;
        /* ControllerParams.max_horizon / initial_horizon: MPSC is P = 1 */
        c->n2 = cfg->kind == CTL_MPSC ? 1 : cfg->n2;
        c->p_init = c->n2;
        configure_protection(c);
        err = configure_numeric(c);
    }
    if (err) {
        if (why)
            *why = err;
        return -1;
    }
    ctl_reset(c);
    return 0;
}

/* ================================================================================== */
#ifndef PMSM_FIXED
/* floating point: the Python reference, operation for operation                       */

#ifdef PMSM_SINGLE
#define PM_COS cosf
#define PM_SIN sinf
#define PM_CEIL ceilf
#define PM_FABS fabsf
#define PM_INF HUGE_VALF
#else
#define PM_COS cos
#define PM_SIN sin
#define PM_CEIL ceil
#define PM_FABS fabs
#define PM_INF HUGE_VAL
#endif

/* (Sa, Sb, Sc) of V0 ... V7, plant_rt/inverter.py SWITCH_TABLE */
static const int8_t switch_table[8][3] = {
    {0, 0, 0}, {1, 0, 0}, {1, 1, 0}, {0, 1, 0}, {0, 1, 1}, {0, 0, 1}, {1, 0, 1}, {1, 1, 1}};

typedef char pm_double_is_binary64[(sizeof(double) == 8) ? 1 : -1];

#define R(x) ((pm_real)(x))
/* 2.0 * math.pi and math.sqrt(3.0) of the reference, as binary64 literals */
#define TWO_PI (R(2.0) * R(3.141592653589793))
#define SQRT3 R(1.7320508075688772)

static pm_real f64_from_bits(uint64_t bits)
{
    union {
        uint64_t u;
        double d;
    } v;
    v.u = bits;
    return (pm_real)v.d;
}

static const char *configure_numeric(ctl_t *c)
{
    /* decode.py observer_gains: both poles at z = exp(-bw Ts) */
    double z = exp(-c->cfg.speed_bw_rad_s * c->cfg.ts_s);
    c->obs_l1 = R(1.0 - z * z);
    c->obs_l2 = R((1.0 - z) * (1.0 - z) / c->cfg.ts_s);
    return 0;
}

static pm_real sign_r(pm_real x)
{
    return x > R(0.0) ? R(1.0) : (x < R(0.0) ? R(-1.0) : R(0.0));
}

/* plant_rt/motor.py derivs_dq with load 0 */
static void derivs_dq(pm_real i_d, pm_real i_q, pm_real w, pm_real v_d, pm_real v_q,
                      pm_real rs, pm_real ls, pm_real j, pm_real b, pm_real p, pm_real psi,
                      pm_real *did, pm_real *diq, pm_real *dw)
{
    pm_real inv_ls = R(1.0) / ls;
    pm_real te;
    *did = (-rs * i_d + v_d) * inv_ls + w * i_q;
    *diq = (-rs * i_q - psi * w + v_q) * inv_ls - w * i_d;
    te = R(1.5) * p * psi * i_q;
    *dw = (p / j) * (te - R(0.0)) - (b / j) * w;
}

/* dsp_sim/controllers/controller.py predicted_cost (with heun_step inlined) */
static pm_real predicted_cost(const ctl_t *c, pm_real i_d, pm_real i_q, pm_real w,
                              pm_real v_d, pm_real v_q, pm_real omega_ref, int32_t horizon,
                              pm_real bound)
{
    const ctl_config_t *g = &c->cfg;
    pm_real ts = R(g->ts_s), rs = R(g->rs_ohm), ls = R(g->ls_h), j = R(g->j_kgm2);
    pm_real b = R(g->b_nms), p = R(g->pole_pairs), psi = R(g->psi_m_wb);
    pm_real lw = R(g->lambda_omega), li = R(g->lambda_i);
    pm_real cost = R(0.0);
    int32_t step;
    for (step = 1; step <= horizon; step++) {
        pm_real a1, a2, a3, b1, b2, b3, pd, pq, pw, h, dw;
        derivs_dq(i_d, i_q, w, v_d, v_q, rs, ls, j, b, p, psi, &a1, &a2, &a3);
        pd = i_d + ts * a1;
        pq = i_q + ts * a2;
        pw = w + ts * a3;
        derivs_dq(pd, pq, pw, v_d, v_q, rs, ls, j, b, p, psi, &b1, &b2, &b3);
        h = R(0.5) * ts;
        i_d = i_d + h * (a1 + b1);
        i_q = i_q + h * (a2 + b2);
        w = w + h * (a3 + b3);
        dw = w - omega_ref;
        cost += (lw * dw * dw + li * i_d * i_d) / (R(1.0) + (pm_real)step);
#ifndef PMSM_NO_EARLY_EXIT
        if (cost >= bound)
            return cost;
#else
        (void)bound;
#endif
    }
    return cost;
}

/* dsp_sim/controllers/horizon.py clamp_horizon: ceil, then <= 1 -> 1, > N2 -> N2 */
static int32_t clamp_horizon(pm_real p_raw, int32_t n2)
{
    pm_real p = PM_CEIL(p_raw);
    if (p <= R(1.0))
        return 1;
    if (p > (pm_real)n2)
        return n2;
    return (int32_t)p;
}

/* eqs 15-22 literally (dsp_sim/controllers/horizon.py next_horizon) */
static int32_t next_horizon(const ctl_t *c, int32_t p_k, pm_real omega_ref, pm_real omega)
{
    const ctl_config_t *g = &c->cfg;
    pm_real e_k = omega_ref - omega;                              /* (15) */
    pm_real v = R(-0.5) - R(0.5) * sign_r(e_k);                   /* (16) */
    pm_real w_rv = R(g->k2) * omega + R(g->m) * omega * v;        /* (17) */
    pm_real u = sign_r(w_rv - omega);                             /* (18) */
    pm_real dp = R(g->k1) * omega * u;                            /* (19) */
    return clamp_horizon((pm_real)p_k + dp, c->n2);               /* (20-22) */
}

/* dsp_sim/controllers/controller.py estimate_speed: 0 in the first period after RESET */
static pm_real estimate_speed(ctl_t *c, int64_t icount, pm_real count, pm_real theta,
                              pm_real p, pm_real cpr)
{
    const ctl_config_t *g = &c->cfg;
    pm_real ts = R(g->ts_s), omega = R(0.0);
    if (g->speed_est == CTL_SPEED_DIFFERENCE) {
        if (c->have_prev)
            omega = p * TWO_PI * (count - (pm_real)c->prev_count) / (cpr * ts);
        return omega;
    }
    if (g->speed_est == CTL_SPEED_WINDOW) {
        int32_t n = g->speed_window, fill = c->ring_fill, nxt = c->ring_next;
        if (fill > 0) {
            int64_t old = c->ring[((nxt - fill) % n + n) % n];
            omega = p * TWO_PI * (count - (pm_real)old) / (cpr * ((pm_real)fill * ts));
        }
        c->ring[nxt] = icount;
        c->ring_next = (nxt + 1) % n;
        if (fill < n)
            c->ring_fill = fill + 1;
        return omega;
    }
    if (g->speed_est == CTL_SPEED_LOWPASS) {
        pm_real raw = R(0.0), a;
        if (c->have_prev)
            raw = p * TWO_PI * (count - (pm_real)c->prev_count) / (cpr * ts);
        a = ts / (R(g->speed_tau_s) + ts);
        c->w_est = c->w_est + a * (raw - c->w_est);
        return c->w_est;
    }
    /* observer */
    if (!c->have_prev) {
        c->th_est = theta;
        c->w_est = R(0.0);
        return R(0.0);
    }
    {
        pm_real pred = c->th_est + ts * c->w_est;
        pm_real e = theta - pred;
        c->th_est = pred + c->obs_l1 * e;
        c->w_est = c->w_est + c->obs_l2 * e;
    }
    return c->w_est;
}

int32_t ctl_step(ctl_t *c, const ctl_sample_t *s, ctl_output_t *out)
{
    const ctl_config_t *g = &c->cfg;
    pm_real theta, omega, i_d, i_q, omega_ref, vdc, cth, sth, best, err;
    int32_t horizon = c->horizon, best_state = 0, k;

    /* --- decode the sample (dsp_sim/controllers/controller.py decode_sample, decode.py) --- */
    if (g->sensing == CTL_SENSING_IDEAL) {
        theta = f64_from_bits(s->truth_f64[0]);
        omega = f64_from_bits(s->truth_f64[1]);
        i_d = f64_from_bits(s->truth_f64[2]);
        i_q = f64_from_bits(s->truth_f64[3]);
        cth = PM_COS(theta);
        sth = PM_SIN(theta);
    } else {
        pm_real p = R(g->pole_pairs), cpr = R(g->counts_per_rev);
        pm_real count = (pm_real)s->count;
        pm_real half = R(1.0), fs = R(g->adc_fs_a), i_a, i_b, alpha, beta;
        theta = p * TWO_PI * count / cpr;
        omega = estimate_speed(c, s->count, count, theta, p, cpr);
        c->prev_count = s->count;
        c->have_prev = 1;
        for (k = 1; k < g->adc_bits; k++)
            half *= R(2.0);                                       /* 2.0 ** (bits - 1) */
        i_a = ((pm_real)s->adc_a - half) * fs / half;
        i_b = ((pm_real)s->adc_b - half) * fs / half;
        alpha = i_a;                                              /* clarke_ab */
        beta = (i_a + R(2.0) * i_b) / SQRT3;
        cth = PM_COS(theta);
        sth = PM_SIN(theta);
        i_d = alpha * cth + beta * sth;                           /* park */
        i_q = -alpha * sth + beta * cth;
    }

    /* --- position loop --- */
    omega_ref = R(g->kp) * (f64_from_bits(s->theta_ref_f64) - theta);

    /* --- FCS search with early exit --- */
    vdc = (pm_real)s->vdc_dv / R(10.0);
    best = PM_INF;
    for (k = 0; k < 8; k++) {
        pm_real sa = R(switch_table[k][0]), sb = R(switch_table[k][1]);
        pm_real sc = R(switch_table[k][2]);
        pm_real v_al = vdc * (R(2.0) * sa - sb - sc) / R(3.0);
        pm_real v_be = vdc * (sb - sc) / SQRT3;
        pm_real v_d = v_al * cth + v_be * sth;
        pm_real v_q = -v_al * sth + v_be * cth;
        pm_real cost = predicted_cost(c, i_d, i_q, omega, v_d, v_q, omega_ref, horizon, best);
        if (cost < best) {
            best = cost;
            best_state = k;
        }
    }

    /* --- horizon law for the next period --- */
    err = omega_ref - omega;
    if (c->law == CTL_LAW_AAVE) {
        c->horizon = next_horizon(c, horizon, omega_ref, omega);
    } else if (c->law == CTL_LAW_AAVE_RISING) {
        if (PM_FABS(err) > c->prev_abs_err)
            c->horizon = clamp_horizon_int(horizon + 1, c->n2);   /* ceil(P + 1.0) */
        else
            c->horizon = next_horizon(c, horizon, omega_ref, omega);
    }
    c->prev_abs_err = PM_FABS(err);
    c->periods++;

    out->state = best_state;
    out->horizon = horizon;
    out->cost = best;
    return best_state;
}

/* ================================================================================== */
#else /* PMSM_FIXED */

#define Q PM_Q

static int64_t sat64(int64_t v, int64_t lim)
{
    return v > lim ? lim : (v < -lim ? -lim : v);
}

static int32_t iq_checked(double x, int *bad)
{
    if (!(x > -127.0 && x < 127.0))
        *bad = 1;
    return pm_iq(x);
}

/* exp(x) for x <= 0 at configuration time, without the floating-point library */
static double exp_neg(double x)
{
    double term = 1.0, sum = 1.0;
    int n = 0, k;
    while (x < -0.125) {
        x *= 0.5;
        n++;
    }
    for (k = 1; k < 24; k++) {
        term *= x / (double)k;
        sum += term;
    }
    while (n-- > 0)
        sum *= sum;
    return sum;
}

static const char *configure_numeric(ctl_t *c)
{
    const ctl_config_t *g = &c->cfg;
    const double two_pi = 6.283185307179586;
    const double ib = PMSM_BASE_CURRENT_A, wb = PMSM_BASE_SPEED_RAD_S;
    const double vb = PMSM_BASE_VOLTAGE_V, wc = PMSM_COST_BASE_RAD_S;
    const double q32 = 4294967296.0;
    double p = (double)g->pole_pairs, ts = g->ts_s, half = 1.0;
    int bad = 0;
    int32_t j, k;
    double z = exp_neg(-g->speed_bw_rad_s * ts);
    c->lp_a = pm_iq(ts / (g->speed_tau_s + ts));
    c->obs_l1_q28 = (int32_t)pm_i64((1.0 - z * z) * 268435456.0);
    c->obs_l2_q24 = (int32_t)pm_i64((1.0 - z) * (1.0 - z) / (ts * wb) * 16777216.0);
    c->obs_wbts_q32 = pm_i64(wb * ts * q32);
    if (g->speed_est == CTL_SPEED_OBSERVER && wb * ts >= 1.0)
        bad = 1;                  /* the observer's angle prediction would not fit */
    c->a_rs = iq_checked(g->rs_ohm * ts / g->ls_h, &bad);
    c->b_w = iq_checked(wb * ts, &bad);
    c->c_v = iq_checked(vb * ts / (g->ls_h * ib), &bad);
    c->e_psi = iq_checked(g->psi_m_wb * wb * ts / (g->ls_h * ib), &bad);
    c->f_iq = iq_checked(1.5 * p * p * g->psi_m_wb * ib * ts / (g->j_kgm2 * wb), &bad);
    c->g_b = iq_checked(g->b_nms * ts / g->j_kgm2, &bad);
    if (bad)
        return "the model parameters (rs, ls, j, b, psi, p, ts) give a per-unit prediction "
               "coefficient outside +-127: out of the fixed-point range (docs/firmware.md)";
    c->lw = iq_checked(g->lambda_omega, &bad);
    c->li = iq_checked(g->lambda_i * (ib / wc) * (ib / wc), &bad);
    c->w_cost_gain = iq_checked(wb / wc, &bad);
    c->kp = iq_checked(g->kp / wb, &bad);
    c->k2 = iq_checked(g->k2, &bad);
    c->m = iq_checked(g->m, &bad);
    if (bad)
        return "lambda-omega, lambda-i, kp, k2 or m is outside the fixed-point range "
               "(|lambda| < 127, kp < 127 w_b, |k2|, |m| < 127)";
    c->k1_q16 = pm_i64(g->k1 * wb * 65536.0);
    if (c->k1_q16 > ((int64_t)1 << 31))
        return "k1 is too large for the fixed-point build (k1 w_b must be < 32768)";
    c->theta_per_count_q32 = pm_i64(p * two_pi / (double)g->counts_per_rev * q32);
    c->w_per_count = iq_checked(p * two_pi / ((double)g->counts_per_rev * ts * wb), &bad);
    for (k = 1; k < g->adc_bits; k++)
        half *= 2.0;
    c->amp_per_code_q32 = pm_i64(g->adc_fs_a / (half * ib) * q32);
    c->vdc_per_dv_q32 = pm_i64(0.1 / vb * q32);
    c->inv_wb_q32 = pm_i64(q32 / wb);
    c->inv_ib_q32 = pm_i64(q32 / ib);
    if (bad)
        return "cpr and ts give a speed per count outside the fixed-point range";
    c->qj[0] = PM_ONE;
    for (j = 1; j <= PMSM_N2_MAX + 1; j++)
        c->qj[j] = (PM_ONE + (1 + j) / 2) / (1 + j);              /* 1 / (1 + j), rounded */
    return 0;
}

/* constants (Q of the build) */
#define ONE PM_ONE
#define INV_SQRT3 ((int32_t)(0.57735026918962576 * (double)PM_ONE + 0.5))
#define TWO_THIRDS ((int32_t)(0.66666666666666667 * (double)PM_ONE + 0.5))
#define ONE_THIRD ((int32_t)(0.33333333333333333 * (double)PM_ONE + 0.5))
#define TWO_PI_Q32 ((int64_t)26986075409)           /* round(2 pi 2^32) */
#define INV_TWO_PI_Q30 ((int64_t)170891319)         /* round(2^30 / (2 pi)) */

/* (2Sa - Sb - Sc)/3 and (Sb - Sc)/sqrt(3) of V0 ... V7, in Q */
static const int32_t va_coef[8] = {0, TWO_THIRDS, ONE_THIRD, -ONE_THIRD, -TWO_THIRDS,
                                   -ONE_THIRD, ONE_THIRD, 0};
static const int32_t vb_coef[8] = {0, 0, INV_SQRT3, INV_SQRT3, 0, -INV_SQRT3, -INV_SQRT3, 0};

static int64_t mul_sat64(int64_t a, int64_t b)      /* b > 0 */
{
    int64_t lim = INT64_MAX / b;
    if (a > lim)
        return INT64_MAX;
    if (a < -lim)
        return -INT64_MAX;
    return a * b;
}

static int32_t shr_sat(int64_t v, int s)
{
    return pm_sat32(v >> s);
}

static int32_t sgn32(int64_t x)
{
    return (x > 0) - (x < 0);
}

/* one Heun step (eq. 9) in per unit; cvd/cvq = c * v_d / v_q (held over the horizon) */
static void heun_fx(const ctl_t *c, int32_t *id, int32_t *iq, int32_t *w, int32_t cvd,
                    int32_t cvq)
{
    int32_t bw = pm_iq_mpy(c->b_w, *w);
    int64_t kd1 = (((int64_t)bw * *iq - (int64_t)c->a_rs * *id) >> Q) + cvd;
    int64_t kq1 = ((-(int64_t)c->a_rs * *iq - (int64_t)bw * *id - (int64_t)c->e_psi * *w)
                   >> Q) + cvq;
    int64_t kw1 = ((int64_t)c->f_iq * *iq - (int64_t)c->g_b * *w) >> Q;
    int32_t pd = pm_sat32(*id + kd1), pq = pm_sat32(*iq + kq1), pw = pm_sat32(*w + kw1);
    int32_t bw2 = pm_iq_mpy(c->b_w, pw);
    int64_t kd2 = (((int64_t)bw2 * pq - (int64_t)c->a_rs * pd) >> Q) + cvd;
    int64_t kq2 = ((-(int64_t)c->a_rs * pq - (int64_t)bw2 * pd - (int64_t)c->e_psi * pw)
                   >> Q) + cvq;
    int64_t kw2 = ((int64_t)c->f_iq * pq - (int64_t)c->g_b * pw) >> Q;
    *id = pm_sat32(*id + ((kd1 + kd2) >> 1));
    *iq = pm_sat32(*iq + ((kq1 + kq2) >> 1));
    *w = pm_sat32(*w + ((kw1 + kw2) >> 1));
}

static pm_cost predicted_cost_fx(const ctl_t *c, int32_t i_d, int32_t i_q, int32_t w,
                                 int32_t cvd, int32_t cvq, int32_t omega_ref,
                                 int32_t horizon, pm_cost bound)
{
    pm_cost cost = 0;
    int32_t step;
    for (step = 1; step <= horizon; step++) {
        int32_t dw, sq, idsq, term;
        heun_fx(c, &i_d, &i_q, &w, cvd, cvq);
        dw = pm_iq_mpy(pm_sub(w, omega_ref), c->w_cost_gain);    /* (w - w*) / w_cost */
        sq = pm_iq_mpy(dw, dw);
        idsq = pm_iq_mpy(i_d, i_d);
        term = shr_sat((int64_t)c->lw * sq + (int64_t)c->li * idsq, Q);
        cost = pm_add(cost, pm_iq_mpy(term, c->qj[step]));
#ifndef PMSM_NO_EARLY_EXIT
        if (cost >= bound)
            return cost;
#else
        (void)bound;
#endif
    }
    return cost;
}

static int32_t next_horizon_fx(const ctl_t *c, int32_t p_k, int32_t omega_ref, int32_t omega)
{
    /* (15)-(19): u = sign(w_rv - w) = sign(w) sign(K2 - 1 + M v), exactly, with
       2v = -1 - sign(e_k) in {-2, -1, 0}; dP = K1 w u with w in electrical rad/s */
    int32_t e_k = pm_sub(omega_ref, omega);
    int64_t v2 = -1 - sgn32(e_k);
    int64_t factor = 2 * (int64_t)c->k2 + (int64_t)c->m * v2 - 2 * (int64_t)ONE;
    int64_t u = sgn32(omega) * sgn32(factor);
    int64_t dp = (c->k1_q16 * omega * u) >> 16;                  /* Q */
    int64_t raw = ((int64_t)p_k << Q) + sat64(dp, (int64_t)1 << 50);
    int64_t p = (raw + ONE - 1) >> Q;                             /* ceil */
    if (p <= 1)
        return 1;
    if (p > c->n2)
        return c->n2;
    return (int32_t)p;
}

/* controller.py estimate_speed in per unit: 0 in the first period after RESET */
static int32_t estimate_speed_fx(ctl_t *c, int64_t count, int64_t theta_q32)
{
    const ctl_config_t *g = &c->cfg;
    int32_t raw = 0;
    if (g->speed_est == CTL_SPEED_WINDOW) {
        int32_t n = g->speed_window, fill = c->ring_fill, nxt = c->ring_next;
        if (fill > 0) {
            int64_t d = sat64(count - c->ring[((nxt - fill) % n + n) % n], (int64_t)1 << 31);
            raw = pm_sat32(d * c->w_per_count / fill);
        }
        c->ring[nxt] = count;
        c->ring_next = (nxt + 1) % n;
        if (fill < n)
            c->ring_fill = fill + 1;
        return raw;
    }
    if (g->speed_est == CTL_SPEED_OBSERVER) {
        int64_t pred, e;
        if (!c->have_prev) {
            c->th_est_q32 = theta_q32;
            c->w_est = 0;
            return 0;
        }
        pred = c->th_est_q32 + (((int64_t)c->w_est * c->obs_wbts_q32) >> Q);
        e = sat64(theta_q32 - pred, (int64_t)1 << 34);
        c->th_est_q32 = pred + ((e * c->obs_l1_q28) >> 28);
        c->w_est = pm_sat32((int64_t)c->w_est + ((e * c->obs_l2_q24) >> 32));
        return c->w_est;
    }
    if (c->have_prev) {
        int64_t d = sat64(count - c->prev_count, (int64_t)1 << 31);
        raw = pm_sat32(d * c->w_per_count);
    }
    if (g->speed_est == CTL_SPEED_LOWPASS) {
        c->w_est = pm_add(c->w_est, pm_iq_mpy(c->lp_a, pm_sub(raw, c->w_est)));
        return c->w_est;
    }
    return raw;
}

int32_t ctl_step(ctl_t *c, const ctl_sample_t *s, ctl_output_t *out)
{
    const ctl_config_t *g = &c->cfg;
    pm_pos theta_pos, err_pos;
    uint32_t turns;
    int32_t omega, i_d, i_q, cth, sth, omega_ref, vdc, err;
    pm_cost best = PM_COST_MAX;
    int32_t horizon = c->horizon, best_state = 0, k;
    const int64_t pos_lim = (int64_t)1 << 61;

    /* --- decode --- */
    if (g->sensing == CTL_SENSING_IDEAL) {
        int64_t red;
        theta_pos = pm_f64bits_to_fix(s->truth_f64[0], 32, pos_lim);
        red = theta_pos % TWO_PI_Q32;
        if (red < 0)
            red += TWO_PI_Q32;
        turns = (uint32_t)((red * INV_TWO_PI_Q30) >> 30);
        omega = shr_sat(pm_f64bits_to_fix(s->truth_f64[1], 16, (int64_t)1 << 36)
                        * c->inv_wb_q32, 48 - Q);
        i_d = shr_sat(pm_f64bits_to_fix(s->truth_f64[2], 16, (int64_t)1 << 36)
                      * c->inv_ib_q32, 48 - Q);
        i_q = shr_sat(pm_f64bits_to_fix(s->truth_f64[3], 16, (int64_t)1 << 36)
                      * c->inv_ib_q32, 48 - Q);
        cth = pm_cos_turns_q30(turns) >> (30 - Q);
        sth = pm_sin_turns_q30(turns) >> (30 - Q);
    } else {
        int64_t cpr = g->counts_per_rev, count = sat64(s->count, (int64_t)1 << 38);
        int64_t m_count = count % cpr, e_count;
        int32_t half = (int32_t)1 << (g->adc_bits - 1), i_a, i_b, alpha, beta;
        if (m_count < 0)
            m_count += cpr;
        e_count = ((int64_t)g->pole_pairs * m_count) % cpr;      /* electrical counts */
        turns = (uint32_t)(((uint64_t)e_count << 32) / (uint64_t)cpr);
        theta_pos = mul_sat64(count, c->theta_per_count_q32);
        omega = estimate_speed_fx(c, count, theta_pos);
        c->prev_count = count;
        c->have_prev = 1;
        i_a = shr_sat((int64_t)((int32_t)s->adc_a - half) * c->amp_per_code_q32, 32 - Q);
        i_b = shr_sat((int64_t)((int32_t)s->adc_b - half) * c->amp_per_code_q32, 32 - Q);
        alpha = i_a;
        beta = pm_iq_mpy(pm_add(i_a, pm_add(i_b, i_b)), INV_SQRT3);
        cth = pm_cos_turns_q30(turns) >> (30 - Q);
        sth = pm_sin_turns_q30(turns) >> (30 - Q);
        i_d = shr_sat((int64_t)alpha * cth + (int64_t)beta * sth, Q);
        i_q = shr_sat((int64_t)beta * cth - (int64_t)alpha * sth, Q);
    }

    /* --- position loop: w* = Kp (theta* - theta), theta error saturated to +-128 rad --- */
    err_pos = pm_add64(pm_f64bits_to_fix(s->theta_ref_f64, 32, pos_lim), -theta_pos);
    omega_ref = pm_iq_mpy(c->kp, shr_sat(err_pos, 32 - Q));

    /* --- FCS search with early exit --- */
    vdc = shr_sat((int64_t)s->vdc_dv * c->vdc_per_dv_q32, 32 - Q);
    for (k = 0; k < 8; k++) {
        int32_t v_al = pm_iq_mpy(vdc, va_coef[k]);
        int32_t v_be = pm_iq_mpy(vdc, vb_coef[k]);
        int32_t v_d = shr_sat((int64_t)v_al * cth + (int64_t)v_be * sth, Q);
        int32_t v_q = shr_sat((int64_t)v_be * cth - (int64_t)v_al * sth, Q);
        pm_cost cost = predicted_cost_fx(c, i_d, i_q, omega, pm_iq_mpy(c->c_v, v_d),
                                         pm_iq_mpy(c->c_v, v_q), omega_ref, horizon, best);
        if (cost < best) {
            best = cost;
            best_state = k;
        }
    }

    /* --- horizon law --- */
    err = pm_sub(omega_ref, omega);
    if (c->law == CTL_LAW_AAVE) {
        c->horizon = next_horizon_fx(c, horizon, omega_ref, omega);
    } else if (c->law == CTL_LAW_AAVE_RISING) {
        if (pm_abs(err) > c->prev_abs_err)
            c->horizon = clamp_horizon_int(horizon + 1, c->n2);
        else
            c->horizon = next_horizon_fx(c, horizon, omega_ref, omega);
    }
    c->prev_abs_err = pm_abs(err);
    c->periods++;

    out->state = best_state;
    out->horizon = horizon;
    out->cost = best;
    return best_state;
}

#endif /* PMSM_FIXED */
