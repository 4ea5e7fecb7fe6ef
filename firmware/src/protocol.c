/*
 * protocol.c - see protocol.h. Framing code follows the C reference of
 * docs/protocol.md section 4; the state machine follows dsp_sim/process.py SimulatedDsp.
 */
#include "protocol.h"

/* the drive's fault codes are the wire's */
typedef char pfw_fault_codes_agree[(CTL_FAULT_OVERCURRENT == PFW_FAULT_OVERCURRENT
                                    && CTL_FAULT_NO_MOTION == PFW_FAULT_NO_MOTION
                                    && CTL_FAULT_UNDERVOLTAGE == PFW_FAULT_UNDERVOLTAGE
                                    && CTL_FAULT_OVERVOLTAGE == PFW_FAULT_OVERVOLTAGE
                                    && CTL_FAULT_NONE == PFW_FAULT_NONE) ? 1 : -1];

/* ---------------------------------------------------------------------------------- */
/* framing                                                                             */

uint16_t pfw_crc16(const pm_byte *data, size_t len)
{
    uint16_t crc = 0xFFFFu;
    while (len--) {
        int bit;
        crc ^= (uint16_t)((uint16_t)(*data++ & 0xFFu) << 8);
        for (bit = 0; bit < 8; bit++)
            crc = (crc & 0x8000u) ? (uint16_t)((uint16_t)(crc << 1) ^ 0x1021u)
                                  : (uint16_t)(crc << 1);
    }
    return crc;
}

int pfw_cobs_decode(const pm_byte *in, size_t n, pm_byte *out, size_t out_max)
{
    size_t i = 0, o = 0;
    if (n == 0)
        return -1;
    while (i < n) {
        unsigned code = in[i++] & 0xFFu, k;
        if (code == 0 || i + code - 1 > n)
            return -1;
        for (k = 1; k < code; k++) {
            unsigned b = in[i++] & 0xFFu;
            if (b == 0 || o >= out_max)
                return -1;
            out[o++] = (pm_byte)b;
        }
        if (code != 0xFFu && i < n) {        /* a block shorter than 254 ends in a zero, */
            if (o >= out_max)                /* except the last one                      */
                return -1;
            out[o++] = 0;
        }
    }
    return (int)o;
}

int pfw_frame_decode(const pm_byte *pkt, size_t n, unsigned *id, pm_byte payload[8])
{
    pm_byte raw[PFW_RAW_BYTES];
    uint16_t rx;
    int k;
    if (pfw_cobs_decode(pkt, n, raw, PFW_RAW_BYTES) != PFW_RAW_BYTES)
        return -1;
    rx = (uint16_t)((uint16_t)(raw[9] & 0xFFu) | (uint16_t)((uint16_t)(raw[10] & 0xFFu) << 8));
    if (pfw_crc16(raw, 9) != rx)
        return -2;
    *id = raw[0] & 0xFFu;
    for (k = 0; k < 8; k++)
        payload[k] = (pm_byte)(raw[1 + k] & 0xFFu);
    return 0;
}

int pfw_frame_encode(unsigned id, const pm_byte payload[8], pm_byte out[PFW_WIRE_BYTES])
{
    pm_byte raw[PFW_RAW_BYTES];
    uint16_t crc;
    size_t code_at = 0, o = 1;
    int k;
    raw[0] = (pm_byte)(id & 0xFFu);
    for (k = 0; k < 8; k++)
        raw[1 + k] = (pm_byte)(payload[k] & 0xFFu);
    crc = pfw_crc16(raw, 9);
    raw[9] = (pm_byte)(crc & 0xFFu);
    raw[10] = (pm_byte)(crc >> 8);
    for (k = 0; k < PFW_RAW_BYTES; k++) {
        if (raw[k] == 0) {
            out[code_at] = (pm_byte)(o - code_at);
            code_at = o++;
        } else {
            out[o++] = raw[k];
        }
    }
    out[code_at] = (pm_byte)(o - code_at);
    out[o++] = 0;                            /* delimiter */
    return (int)o;
}

/* ---------------------------------------------------------------------------------- */
/* little-endian fields                                                                */

static uint16_t rd_u16(const pm_byte *b)
{
    return (uint16_t)((uint16_t)(b[0] & 0xFFu) | (uint16_t)((uint16_t)(b[1] & 0xFFu) << 8));
}

static uint32_t rd_u32(const pm_byte *b)
{
    return (uint32_t)(b[0] & 0xFFu) | ((uint32_t)(b[1] & 0xFFu) << 8)
         | ((uint32_t)(b[2] & 0xFFu) << 16) | ((uint32_t)(b[3] & 0xFFu) << 24);
}

static void wr_u16(pm_byte *b, uint16_t v)
{
    b[0] = (pm_byte)(v & 0xFFu);
    b[1] = (pm_byte)((v >> 8) & 0xFFu);
}

static void wr_u32(pm_byte *b, uint32_t v)
{
    wr_u16(b, (uint16_t)(v & 0xFFFFu));
    wr_u16(b + 2, (uint16_t)(v >> 16));
}

/* ---------------------------------------------------------------------------------- */
/* state machine                                                                       */

static void forget_sample(pfw_t *p)
{
    p->have_ref = 0;
    p->truth_seen = 0;
    p->pos_ok = 0;
}

static void discard_staged(pfw_t *p)
{
    p->staged = p->ctl->cfg;
    p->staged_n = 0;
}

static void session_reset(pfw_t *p)
{
    ctl_reset(p->ctl);
    p->pos_seq_valid = 0;
    p->have_last = 0;
    p->have_raw_count = 0;
    p->count = 0;
    p->fault = 0;
    p->pos_tripped = 0;
    forget_sample(p);
}

void pfw_init(pfw_t *p, ctl_t *ctl, pfw_send_fn send, pfw_clock_fn clock_ns, void *user)
{
    pfw_stats_t zero = {0};
    p->ctl = ctl;
    p->send = send;
    p->clock_ns = clock_ns;
    p->user = user;
    p->ts_ns = (uint32_t)(ctl->cfg.ts_s * 1e9 + 0.5);
    p->truth_expected = 0;
    p->rx_len = 0;
    p->stats = zero;
    p->last_loop_ns = 0;
    session_reset(p);
    discard_staged(p);
}

static void send_ident(pfw_t *p)
{
    const char *name = PFW_FW_NAME;
    pm_byte b[8];
    int k;
    wr_u16(b, PFW_PROTOCOL_VERSION);
    b[2] = PFW_FW_MAJOR;
    b[3] = PFW_FW_MINOR;
    for (k = 0; k < 4; k++)
        b[4 + k] = (pm_byte)(name[k] & 0xFF);
    p->send(p->user, PFW_IDENT, b);
    /* IDENT_CAPS: every parameter can be set, every controller kind is implemented */
    for (k = 0; k < 8; k++)
        b[k] = 0;
    wr_u32(b, (uint32_t)((1ul << PFW_N_PARAMS) - 1u));
    b[4] = (pm_byte)((1u << CTL_MPSC) | (1u << CTL_NMPSC) | (1u << CTL_AAVE)
                     | (1u << CTL_AAVE_RISING));
    b[5] = PFW_CAP_COMMIT;
    p->send(p->user, PFW_IDENT_CAPS, b);
    {
        const char *build = PFW_BUILD_ID;
        int end = 0;
        for (k = 0; k < 8; k++) {
            if (!end && build[k] == 0)
                end = 1;
            b[k] = end ? 0 : (pm_byte)(build[k] & 0xFF);
        }
    }
    p->send(p->user, PFW_IDENT_BUILD, b);
}

/* ---------------------------------------------------------------------------------- */
/* parameters (protocol v2): the wire value of each id <-> the ctl_config_t field      */

static const int param_types[PFW_N_PARAMS] = PFW_PARAM_TYPES;

/* binary64 bits <-> double (the host build's double is binary64; configuration only) */
static double param_f64(const pm_byte *b)
{
    union {
        uint64_t u;
        double d;
    } v;
    v.u = pm_rd_u64le(b);
    return v.d;
}

static void wr_f64(pm_byte *b, double d)
{
    union {
        uint64_t u;
        double d;
    } v;
    int k;
    v.d = d;
    for (k = 0; k < 8; k++)
        b[k] = (pm_byte)((v.u >> (8 * k)) & 0xFFu);
}

static double *param_double(ctl_config_t *g, unsigned pid)
{
    switch (pid) {
    case PFW_PARAM_LAMBDA_OMEGA: return &g->lambda_omega;
    case PFW_PARAM_LAMBDA_I: return &g->lambda_i;
    case PFW_PARAM_KP: return &g->kp;
    case PFW_PARAM_K1: return &g->k1;
    case PFW_PARAM_K2: return &g->k2;
    case PFW_PARAM_M: return &g->m;
    case PFW_PARAM_RS: return &g->rs_ohm;
    case PFW_PARAM_LS: return &g->ls_h;
    case PFW_PARAM_PSI_M: return &g->psi_m_wb;
    case PFW_PARAM_J: return &g->j_kgm2;
    case PFW_PARAM_B: return &g->b_nms;
    case PFW_PARAM_TS: return &g->ts_s;
    case PFW_PARAM_ADC_FS: return &g->adc_fs_a;
    case PFW_PARAM_SPEED_TAU: return &g->speed_tau_s;
    case PFW_PARAM_SPEED_BW: return &g->speed_bw_rad_s;
    case PFW_PARAM_OC_TRIP: return &g->protect_overcurrent_a;
    case PFW_PARAM_STILL_CURRENT: return &g->protect_no_motion_a;
    case PFW_PARAM_VDC_MIN: return &g->protect_vdc_min_v;
    case PFW_PARAM_VDC_MAX: return &g->protect_vdc_max_v;
    default: return 0;
    }
}

static int32_t *param_int(ctl_config_t *g, unsigned pid)
{
    switch (pid) {
    case PFW_PARAM_N2: return &g->n2;
    case PFW_PARAM_POLE_PAIRS: return &g->pole_pairs;
    case PFW_PARAM_CPR: return &g->counts_per_rev;
    case PFW_PARAM_ADC_BITS: return &g->adc_bits;
    case PFW_PARAM_SPEED_WINDOW: return &g->speed_window;
    case PFW_PARAM_STILL_PERIODS: return &g->protect_no_motion_periods;
    default: return 0;
    }
}

/* the value parameter pid holds, as its 8 wire bytes; -1 if there is no such id */
static int param_read(const ctl_config_t *cfg, unsigned pid, pm_byte out[8])
{
    ctl_config_t g = *cfg;
    double *d;
    int32_t *i;
    int k;
    if (pid >= PFW_N_PARAMS)
        return -1;
    for (k = 0; k < 8; k++)
        out[k] = 0;
    if ((d = param_double(&g, pid)) != 0)
        wr_f64(out, *d);
    else if ((i = param_int(&g, pid)) != 0)
        wr_u32(out, (uint32_t)*i);    /* u8/u16 values fit: the upper bytes are 0 */
    else if (pid == PFW_PARAM_CONTROLLER)
        out[0] = (pm_byte)g.kind;
    else if (pid == PFW_PARAM_SENSING)
        out[0] = (pm_byte)g.sensing;
    else if (pid == PFW_PARAM_SPEED_ESTIMATOR)
        out[0] = (pm_byte)g.speed_est;
    else
        return -1;
    return 0;
}

/* stage parameter pid from its wire bytes into g, checked on its own range (the rules
   between settings wait for COMMIT): 0, or the NACK reason; g unchanged on a refusal */
static int param_stage(ctl_config_t *staged, unsigned pid, const pm_byte b[8])
{
    ctl_config_t g = *staged;
    double *d;
    int32_t *i;
    int k, type;
    if (pid >= PFW_N_PARAMS)
        return PFW_NACK_UNKNOWN_PARAM;
    type = param_types[pid];
    if ((d = param_double(&g, pid)) != 0) {
        double v = param_f64(b);
        if (v != v || v - v != 0.0)          /* NaN or +-inf */
            return PFW_NACK_BAD_VALUE;
        *d = v;
    } else if ((i = param_int(&g, pid)) != 0) {
        int width = type == PFW_T_U8 ? 1 : type == PFW_T_U16 ? 2 : 4;
        uint32_t v = 0;
        for (k = width; k < 8; k++)           /* bytes beyond the type's width: refused */
            if (b[k] & 0xFFu)
                return PFW_NACK_OUT_OF_RANGE;
        for (k = 0; k < width; k++)
            v |= (uint32_t)(b[k] & 0xFFu) << (8 * k);
        if (v > 0x7FFFFFFFu)
            return PFW_NACK_OUT_OF_RANGE;
        *i = (int32_t)v;
    } else {
        int code = b[0] & 0xFF;
        for (k = 1; k < 8; k++)
            if (b[k] & 0xFFu)
                return PFW_NACK_BAD_VALUE;
        if (pid == PFW_PARAM_CONTROLLER)
            g.kind = code;
        else if (pid == PFW_PARAM_SPEED_ESTIMATOR)
            g.speed_est = code;
        else
            g.sensing = code;
        if (g.kind < CTL_MPSC || g.kind > CTL_AAVE_RISING
            || (g.sensing != CTL_SENSING_IDEAL && g.sensing != CTL_SENSING_CODES)
            || g.speed_est < CTL_SPEED_DIFFERENCE || g.speed_est > CTL_SPEED_OBSERVER)
            return PFW_NACK_BAD_VALUE;
    }
    if (ctl_check_config(&g, 0) != 0)
        return PFW_NACK_OUT_OF_RANGE;
    *staged = g;
    return 0;
}

static void send_nack(pfw_t *p, unsigned msg_id, unsigned pid, int reason)
{
    pm_byte b[8] = {0};
    b[0] = (pm_byte)msg_id;
    b[1] = (pm_byte)pid;
    b[2] = (pm_byte)reason;
    p->stats.nacks++;
    p->send(p->user, PFW_NACK, b);
}

/* PARAM_VALUE of pid as cfg holds it (the applied settings, or the staged ones) */
static void send_value(pfw_t *p, const ctl_config_t *cfg, unsigned pid)
{
    pm_byte b[8];
    if (param_read(cfg, pid, b) != 0) {
        send_nack(p, PFW_PARAM_GET, pid, PFW_NACK_UNKNOWN_PARAM);
        return;
    }
    p->send(p->user, PFW_PARAM_VALUE_BASE + pid, b);
}

/* CONTROL COMMIT: the staged settings checked together and applied all or none */
static void commit(pfw_t *p)
{
    const char *why = 0;
    pm_byte b[8] = {0};
    if (ctl_configure(p->ctl, &p->staged, &why) != 0) {   /* ctl unchanged on failure */
        int rule = p->staged.lambda_omega == 0.0 && p->staged.lambda_i == 0.0;
        b[0] = PFW_CONTROL;
        b[1] = PFW_PARAM_LAMBDA_OMEGA;
        b[2] = (pm_byte)(rule ? PFW_NACK_BAD_VALUE : PFW_NACK_OUT_OF_RANGE);
        b[3] = (pm_byte)(rule ? PFW_RULE_LAMBDAS_BOTH_ZERO : 0);
        p->stats.nacks++;
        p->send(p->user, PFW_NACK, b);
        discard_staged(p);
        return;
    }
    b[0] = (pm_byte)(p->staged_n > 255u ? 255u : p->staged_n);
    p->stats.commits++;
    session_reset(p);                        /* the controller is in its RESET state */
    discard_staged(p);
    p->send(p->user, PFW_COMMITTED, b);
}

static void compute(pfw_t *p, uint16_t seq, const pm_byte *b)
{
    pm_byte *a = p->last_payload;
    uint32_t dt = 0, t0 = 0, lt;
    int32_t state, horizon;
    int fault = PFW_FAULT_NONE;
    unsigned flags = 0;
    p->sample.adc_a = rd_u16(b + 2);
    p->sample.adc_b = rd_u16(b + 4);
    p->sample.vdc_dv = rd_u16(b + 6);
    p->sample.count = p->count;
    forget_sample(p);
    if (p->pos_tripped)
        p->fault = 1;                        /* the drive tripped: stop switching */
    /* the fault state: V0, ACT_FAULT and the code as the horizon, the controller not
       run. SENSE_TRIPPED wins over a fault the drive latched before (the code becomes 5,
       as dsp_sim/kernels.py on_sensor_cur); else the drive protection of this sample
       (outside the loop time: the clock runs around ctl_step only, firmware/pil/main.c) */
    if (p->fault || (fault = ctl_protect(p->ctl, &p->sample)) != PFW_FAULT_NONE) {
        state = 0;
        horizon = p->fault ? PFW_FAULT_BENCH_TRIP : fault;
        flags |= PFW_ACT_FAULT;
        p->stats.fault_answers++;
    } else {
        if (p->clock_ns)
            t0 = p->clock_ns(p->user);
        state = ctl_step(p->ctl, &p->sample, &p->last_out);
        if (p->clock_ns)
            dt = p->clock_ns(p->user) - t0;  /* modulo 2^32 */
        horizon = p->last_out.horizon;
        p->stats.computed++;
        if (dt > p->ts_ns) {
            flags |= PFW_ACT_OVERRUN;
            p->stats.overruns++;
        }
    }
    p->last_loop_ns = dt;
    lt = dt / 100u;
    wr_u16(a, seq);
    a[2] = (pm_byte)state;
    a[3] = (pm_byte)flags;
    wr_u16(a + 4, (uint16_t)(horizon < 1 ? 1 : (horizon > 0xFFFF ? 0xFFFF : horizon)));
    wr_u16(a + 6, (uint16_t)(lt > 0xFFFFu ? 0xFFFFu : lt));
    p->last_seq = seq;
    p->have_last = 1;
    p->send(p->user, PFW_ACTUATION, a);
}

int pfw_handle(pfw_t *p, unsigned id, const pm_byte b[8])
{
    switch (id) {
    case PFW_SENSOR_CUR: {
        uint16_t seq = rd_u16(b);
        if (p->have_last && seq == p->last_seq) {
            /* the bench re-sent a period: the same answer, the controller untouched; the
               re-sent REFERENCE/TRUTH/SENSOR_POS are used up too, so that they never
               count as the next period's (tests/test_fault_injection.py found that bug
               in dsp_sim/process.py) */
            p->stats.resent_answers++;
            forget_sample(p);
            p->send(p->user, PFW_ACTUATION, p->last_payload);
        } else if (!p->pos_seq_valid || seq != p->pos_seq || !p->pos_ok) {
            /* part of the sample lost or reordered: stay silent */
            p->stats.incomplete_samples++;
            p->pos_ok = 0;
        } else {
            compute(p, seq, b);
        }
        return PFW_OK;
    }
    case PFW_SENSOR_POS: {
        uint32_t raw = rd_u32(b + 2);
        p->pos_seq = rd_u16(b);
        p->pos_seq_valid = 1;
        p->pos_tripped = (b[6] & PFW_SENSE_TRIPPED) != 0;
        p->pos_ok = p->have_ref && (!p->truth_expected || p->truth_seen == 0xFu);
        if (!p->have_raw_count)
            p->count = (int64_t)(int32_t)raw;          /* wire value, signed 32-bit */
        else                                           /* difference modulo 2^32 */
            p->count += (int64_t)(int32_t)(uint32_t)(raw - p->raw_count);
        p->raw_count = raw;
        p->have_raw_count = 1;
        return PFW_OK;
    }
    case PFW_REFERENCE:
        p->sample.theta_ref_f64 = pm_rd_u64le(b);
        p->have_ref = 1;
        return PFW_OK;
    case PFW_TRUTH_THETA:
    case PFW_TRUTH_OMEGA:
    case PFW_TRUTH_ID:
    case PFW_TRUTH_IQ:
        p->sample.truth_f64[id - PFW_TRUTH_THETA] = pm_rd_u64le(b);
        p->truth_seen |= 1u << (id - PFW_TRUTH_THETA);
        return PFW_OK;
    case PFW_HELLO:
        p->stats.hellos++;
        if (rd_u16(b) != PFW_PROTOCOL_VERSION)
            p->stats.version_mismatch++;     /* answer anyway, with our version */
        p->ts_ns = rd_u32(b + 2);
        p->truth_expected = (b[6] & PFW_FLAG_TRUTH) != 0;
        discard_staged(p);
        send_ident(p);
        return PFW_OK;
    case PFW_CONTROL:
        if ((b[0] & 0xFFu) == PFW_CMD_STOP)
            return PFW_STOPPED;
        if ((b[0] & 0xFFu) == PFW_CMD_RESET) {
            p->stats.resets++;
            session_reset(p);
            discard_staged(p);
        } else if ((b[0] & 0xFFu) == PFW_CMD_COMMIT) {
            commit(p);
        } else {
            p->stats.bad_commands++;
        }
        return PFW_OK;
    case PFW_PARAM_GET:
        send_value(p, &p->ctl->cfg, b[0] & 0xFFu);
        return PFW_OK;
    case PFW_IDENT:
    case PFW_IDENT_CAPS:
    case PFW_IDENT_BUILD:
    case PFW_NACK:
    case PFW_ACTUATION:
        p->stats.wrong_direction++;
        return PFW_OK;
    default:
        if (id >= PFW_PARAM_SET_BASE && id < PFW_PARAM_SET_BASE + PFW_MAX_PARAMS) {
            unsigned pid = id - PFW_PARAM_SET_BASE;
            int reason = param_stage(&p->staged, pid, b);
            if (reason) {
                send_nack(p, id, pid, reason);
            } else {
                p->stats.param_sets++;
                p->staged_n++;
                send_value(p, &p->staged, pid);
            }
        } else if (id >= PFW_PARAM_VALUE_BASE && id < PFW_PARAM_VALUE_BASE + PFW_MAX_PARAMS) {
            p->stats.wrong_direction++;
        } else {
            p->stats.unknown_ids++;
        }
        return PFW_OK;
    }
}

int pfw_feed(pfw_t *p, const pm_byte *data, size_t n)
{
    size_t i;
    for (i = 0; i < n; i++) {
        pm_byte c = (pm_byte)(data[i] & 0xFFu);
        if (c != 0) {
            if (p->rx_len >= PFW_RX_MAX) {   /* no delimiter for too long: garbage */
                p->stats.framing_errors++;
                p->rx_len = 0;
            }
            p->rx[p->rx_len++] = c;
            continue;
        }
        {
            unsigned id;
            pm_byte payload[8];
            int r = pfw_frame_decode(p->rx, p->rx_len, &id, payload);
            p->rx_len = 0;
            if (r == -2) {
                p->stats.crc_errors++;
            } else if (r != 0) {
                p->stats.framing_errors++;
            } else {
                p->stats.frames++;
                if (pfw_handle(p, id, payload) == PFW_STOPPED)
                    return PFW_STOPPED;
            }
        }
    }
    return PFW_OK;
}
