/*
 * unit.c - C unit tests of the reference firmware (make check): framing against the
 * worked example of docs/protocol.md, binary64 decoding, the fixed-point helpers and
 * trigonometry, the 32-bit encoder unwrap and the cached re-answer of the protocol, the
 * drive protection (ctl_protect: levels, order, latch; over the protocol: V0 + ACT_FAULT
 * with the code in the horizon field until RESET, the parameters and their ranges).
 */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "controller.h"
#include "pmsm_math.h"
#include "protocol.h"

static int failures;

#define CHECK(cond)                                                                  \
    do {                                                                             \
        if (!(cond)) {                                                               \
            printf("FAIL %s:%d: %s\n", __FILE__, __LINE__, #cond);                   \
            failures++;                                                              \
        }                                                                            \
    } while (0)

static pm_byte sent_payload[8];
static unsigned sent_id, sent_count;

static void capture(void *user, unsigned id, const pm_byte payload[8])
{
    (void)user;
    memcpy(sent_payload, payload, sizeof sent_payload);
    sent_id = id;
    sent_count++;
}

static uint64_t bits_of(double d)
{
    uint64_t u;
    memcpy(&u, &d, 8);
    return u;
}

static void put_f64(pm_byte *b, double d)
{
    uint64_t u = bits_of(d);
    int k;
    for (k = 0; k < 8; k++)
        b[k] = (pm_byte)((u >> (8 * k)) & 0xFF);
}

static void test_framing(void)
{
    const pm_byte check[9] = {'1', '2', '3', '4', '5', '6', '7', '8', '9'};
    /* Actuation(seq=258, state=5, flags=0, horizon=3, loop_time_100ns=123) */
    const pm_byte payload[8] = {0x02, 0x01, 0x05, 0x00, 0x03, 0x00, 0x7b, 0x00};
    const pm_byte wire[13] = {0x05, 0x20, 0x02, 0x01, 0x05, 0x02, 0x03,
                              0x02, 0x7b, 0x03, 0x37, 0x84, 0x00};
    pm_byte out[13], back[8];
    unsigned id = 0;
    CHECK(pfw_crc16(check, 9) == 0x29B1);
    CHECK(pfw_frame_encode(0x20, payload, out) == 13);
    CHECK(memcmp(out, wire, 13) == 0);
    CHECK(pfw_frame_decode(wire, 12, &id, back) == 0 && id == 0x20);
    CHECK(memcmp(back, payload, 8) == 0);
    out[3] ^= 0x40;
    CHECK(pfw_frame_decode(out, 12, &id, back) == -2);          /* CRC error */
    CHECK(pfw_frame_decode(wire, 11, &id, back) == -1);         /* truncated */
    CHECK(pfw_frame_decode(wire, 0, &id, back) == -1);          /* empty */
}

static void test_f64(void)
{
    CHECK(pm_f64bits_to_fix(bits_of(1.0), 32, INT64_MAX) == ((int64_t)1 << 32));
    CHECK(pm_f64bits_to_fix(bits_of(-2.5), 16, INT64_MAX) == -(int64_t)(2.5 * 65536));
    CHECK(pm_f64bits_to_fix(bits_of(0.0), 32, INT64_MAX) == 0);
    CHECK(pm_f64bits_to_fix(bits_of(1e300), 32, 1000) == 1000);
    CHECK(pm_f64bits_to_fix(bits_of(-INFINITY), 32, 1000) == -1000);
    CHECK(pm_f64bits_to_fix(bits_of(NAN), 32, 1000) == 0);
    CHECK(pm_f64bits_to_fix(bits_of(3.0 / 65536.0 / 2.0), 16, 1000) == 2);  /* 1.5 -> 2 */
    CHECK(pm_f64bits_to_fix(bits_of(1e-30), 32, 1000) == 0);
}

static void test_fixed_helpers(void)
{
#ifdef PMSM_FIXED
    int32_t k;
    double worst = 0.0;
    CHECK(pm_iq_mpy(pm_iq(1.5), pm_iq(-2.0)) == pm_iq(-3.0));
    CHECK(pm_iq_mpy(pm_iq(100.0), pm_iq(100.0)) == INT32_MAX);  /* saturates */
    CHECK(pm_iq_div(pm_iq(1.0), pm_iq(4.0)) == pm_iq(0.25));
    CHECK(pm_add(INT32_MAX, 5) == INT32_MAX && pm_sub(INT32_MIN, 5) == INT32_MIN);
    for (k = 0; k < 100000; k++) {
        uint32_t t = (uint32_t)k * 42949u + 12345u;
        double a = 2.0 * 3.141592653589793 * (double)t / 4294967296.0;
        double es = fabs(pm_sin_turns_q30(t) / 1073741824.0 - sin(a));
        double ec = fabs(pm_cos_turns_q30(t) / 1073741824.0 - cos(a));
        if (es > worst)
            worst = es;
        if (ec > worst)
            worst = ec;
    }
    CHECK(worst < 6e-6);
#endif
}

static void send_frame(pfw_t *p, unsigned id, const pm_byte payload[8])
{
    pm_byte wire[13];
    pfw_frame_encode(id, payload, wire);
    CHECK(pfw_feed(p, wire, 13) == PFW_OK);
}

/* one sample's three frames: REFERENCE 0, SENSOR_POS (count, status), SENSOR_CUR (phase
 * codes 2048 + ca / cb, the DC link in 0.1 V) */
static void send_sample(pfw_t *p, uint16_t seq, int32_t count, int32_t ca, int32_t cb,
                        uint16_t vdc_dv, unsigned status)
{
    pm_byte b[8] = {0};
    uint32_t c = (uint32_t)count;
    uint16_t a = (uint16_t)(2048 + ca), bb = (uint16_t)(2048 + cb);
    put_f64(b, 0.0);
    send_frame(p, PFW_REFERENCE, b);
    memset(b, 0, 8);
    b[0] = (pm_byte)(seq & 0xFF);
    b[1] = (pm_byte)(seq >> 8);
    b[2] = (pm_byte)(c & 0xFF);
    b[3] = (pm_byte)((c >> 8) & 0xFF);
    b[4] = (pm_byte)((c >> 16) & 0xFF);
    b[5] = (pm_byte)((c >> 24) & 0xFF);
    b[6] = (pm_byte)status;
    send_frame(p, PFW_SENSOR_POS, b);
    b[2] = (pm_byte)(a & 0xFF);
    b[3] = (pm_byte)(a >> 8);
    b[4] = (pm_byte)(bb & 0xFF);
    b[5] = (pm_byte)(bb >> 8);
    b[6] = (pm_byte)(vdc_dv & 0xFF);
    b[7] = (pm_byte)(vdc_dv >> 8);
    send_frame(p, PFW_SENSOR_CUR, b);
}

/* a sample at 0 A on both phases and 540 V, status 0 */
static void sample(pfw_t *p, uint16_t seq, int32_t count)
{
    send_sample(p, seq, count, 0, 0, 5400, 0);
}

static void test_protocol(void)
{
    static ctl_t ctl;
    static pfw_t p;
    ctl_config_t cfg;
    pm_byte b[8] = {0};
    pm_byte garbage[5] = {0x11, 0x22, 0x33, 0x44, 0x00};
    const char *why = 0;
    ctl_default_config(&cfg);
    cfg.sensing = CTL_SENSING_CODES;
    cfg.kind = CTL_NMPSC;
    cfg.n2 = 3;
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0);
    pfw_init(&p, &ctl, capture, 0, 0);
    /* HELLO -> IDENT */
    b[0] = 1;
    b[2] = 0xA0;
    b[3] = 0x86;
    b[4] = 0x01;                         /* ts_ns = 100000 */
    b[6] = PFW_FLAG_LOCKSTEP;
    send_frame(&p, PFW_HELLO, b);
    /* IDENT, IDENT_CAPS, IDENT_BUILD (protocol 2) */
    CHECK(sent_count == 3 && sent_id == PFW_IDENT_BUILD);
    CHECK(memcmp(sent_payload, PFW_BUILD_ID, strlen(PFW_BUILD_ID)) == 0);
    /* garbage is counted, not fatal */
    CHECK(pfw_feed(&p, garbage, 5) == PFW_OK && p.stats.framing_errors == 1);
    /* a sample near the 32-bit wrap, then one across it: the multi-turn count is
       continuous */
    sample(&p, 0, INT32_MAX - 1);
    CHECK(sent_id == PFW_ACTUATION && sent_count == 4);
    sample(&p, 1, INT32_MIN + 1);        /* +3 counts across the wrap */
    CHECK(p.count == (int64_t)INT32_MAX + 2);
    CHECK(sent_count == 5 && sent_payload[4] == 3);   /* horizon 3 */
    /* SENSOR_CUR again with the last seq: cached answer, no computation */
    memset(b, 0, 8);
    b[0] = 1;
    send_frame(&p, PFW_SENSOR_CUR, b);
    CHECK(sent_count == 6 && p.stats.resent_answers == 1 && p.stats.computed == 2);
    /* SENSOR_CUR without its REFERENCE/SENSOR_POS: silent */
    b[0] = 2;
    send_frame(&p, PFW_SENSOR_CUR, b);
    CHECK(sent_count == 6 && p.stats.incomplete_samples == 1);
    /* PARAM_SET n2 = 5 -> PARAM_VALUE n2 = 5, staged; COMMIT applies it; n2 = 0 -> NACK
       OUT_OF_RANGE */
    memset(b, 0, 8);
    b[0] = 5;
    send_frame(&p, PFW_PARAM_SET_BASE + PFW_PARAM_N2, b);
    CHECK(sent_id == PFW_PARAM_VALUE_BASE + PFW_PARAM_N2 && sent_payload[0] == 5);
    CHECK(ctl.cfg.n2 != 5 && p.staged.n2 == 5);
    memset(b, 0, 8);
    b[0] = PFW_CMD_COMMIT;
    send_frame(&p, PFW_CONTROL, b);
    CHECK(sent_id == PFW_COMMITTED && sent_payload[0] == 1);
    CHECK(ctl.cfg.n2 == 5 && ctl.n2 == 5 && ctl.horizon == 5 && p.have_last == 0);
    b[0] = 0;
    send_frame(&p, PFW_PARAM_SET_BASE + PFW_PARAM_N2, b);
    CHECK(sent_id == PFW_NACK && sent_payload[1] == PFW_PARAM_N2
          && sent_payload[2] == PFW_NACK_OUT_OF_RANGE && ctl.cfg.n2 == 5);
    /* PARAM_SET kp = 400.0 (binary64), PARAM_GET reads it back */
    put_f64(b, 400.0);
    send_frame(&p, PFW_PARAM_SET_BASE + PFW_PARAM_KP, b);
    memset(b, 0, 8);
    b[0] = PFW_CMD_COMMIT;
    send_frame(&p, PFW_CONTROL, b);
    CHECK(ctl.cfg.kp == 400.0);
    memset(b, 0, 8);
    b[0] = PFW_PARAM_KP;
    send_frame(&p, PFW_PARAM_GET, b);
    put_f64(b, 400.0);
    CHECK(sent_id == PFW_PARAM_VALUE_BASE + PFW_PARAM_KP && memcmp(sent_payload, b, 8) == 0);
    /* an unknown parameter id, an unknown controller code */
    memset(b, 0, 8);
    send_frame(&p, PFW_PARAM_SET_BASE + 31, b);
    CHECK(sent_id == PFW_NACK && sent_payload[2] == PFW_NACK_UNKNOWN_PARAM);
    b[0] = 9;
    send_frame(&p, PFW_PARAM_SET_BASE + PFW_PARAM_CONTROLLER, b);
    CHECK(sent_id == PFW_NACK && sent_payload[2] == PFW_NACK_BAD_VALUE
          && ctl.cfg.kind == CTL_NMPSC);
    /* STOP */
    memset(b, 0, 8);
    b[0] = PFW_CMD_STOP;
    {
        pm_byte wire[13];
        pfw_frame_encode(PFW_CONTROL, b, wire);
        CHECK(pfw_feed(&p, wire, 13) == PFW_STOPPED);
    }
}

/* ---------------------------------------------------------------------------------- */
/* drive protection                                                                    */

static ctl_sample_t cur_sample(int64_t count, int32_t ca, int32_t cb, uint16_t vdc_dv)
{
    ctl_sample_t s;
    memset(&s, 0, sizeof s);
    s.count = count;
    s.adc_a = (uint16_t)(2048 + ca);     /* 12 bits: code 2048 = 0 A */
    s.adc_b = (uint16_t)(2048 + cb);
    s.vdc_dv = vdc_dv;
    return s;
}

static void protect_config(ctl_config_t *cfg)
{
    ctl_default_config(cfg);
    cfg->sensing = CTL_SENSING_CODES;
    cfg->kind = CTL_NMPSC;
    cfg->n2 = 3;
    cfg->adc_bits = 12;
    cfg->adc_fs_a = 50.0;
}

static void test_protection_levels(void)
{
    static ctl_t ctl;
    ctl_config_t cfg;
    ctl_sample_t s;
    const char *why = 0;
    /* defaults: every check off, 20 periods */
    ctl_default_config(&cfg);
    CHECK(cfg.protect_overcurrent_a == 0.0 && cfg.protect_no_motion_a == 0.0
          && cfg.protect_no_motion_periods == 20 && cfg.protect_vdc_min_v == 0.0
          && cfg.protect_vdc_max_v == 0.0);
    protect_config(&cfg);
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0);
    CHECK(!ctl.prot_oc_on && !ctl.prot_still_on && !ctl.prot_vmin_on && !ctl.prot_vmax_on);
    s = cur_sample(0, 2047, -2048, 0);   /* full scale, no DC link: nothing trips */
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE);
    CHECK(ctl.prot_have == 1);           /* the count is remembered with the check off */
    /* the levels: floor(I 2^(bits-1) / FS), ceil(10 V_min), floor(10 V_max) */
    cfg.protect_overcurrent_a = 10.0;    /* 10 * 2048 / 50 = 409.6 -> 409 */
    cfg.protect_no_motion_a = 5.0;       /* 204.8 -> 204 */
    cfg.protect_vdc_min_v = 300.01;      /* 3000.1 -> 3001 */
    cfg.protect_vdc_max_v = 600.07;      /* 6000.7000000000007 -> 6000 */
    cfg.protect_no_motion_periods = 3;
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0);
    CHECK(ctl.prot_half == 2048 && ctl.prot_oc_codes == 409 && ctl.prot_still_codes == 204);
    CHECK(ctl.prot_vmin_dv == 3001 && ctl.prot_vmax_dv == 6000 && ctl.prot_still_n == 3);
    cfg.protect_overcurrent_a = 25.0;    /* exactly 1024 */
    cfg.protect_vdc_min_v = 300.0;       /* exactly 3000 */
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0);
    CHECK(ctl.prot_oc_codes == 1024 && ctl.prot_vmin_dv == 3000);
    /* a level so high it is never reached (FS tiny): saturated, not overflowed */
    cfg.adc_fs_a = 1e-300;
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0 && ctl.prot_oc_codes == INT32_MAX);
    /* the ranges: 0 ... 1e4 A, 1 ... 65535, 0 ... 6553 V */
    protect_config(&cfg);
    cfg.protect_overcurrent_a = 1e4;
    cfg.protect_no_motion_a = 1e4;
    cfg.protect_no_motion_periods = 65535;
    cfg.protect_vdc_min_v = 6553.0;
    cfg.protect_vdc_max_v = 6553.0;
    CHECK(ctl_check_config(&cfg, 1) == 0);
    cfg.protect_overcurrent_a = 10000.5;
    CHECK(ctl_check_config(&cfg, 0) != 0);
    cfg.protect_overcurrent_a = -1.0;
    CHECK(ctl_check_config(&cfg, 0) != 0);
    cfg.protect_overcurrent_a = 0.0;
    cfg.protect_no_motion_a = -0.5;
    CHECK(ctl_check_config(&cfg, 0) != 0);
    cfg.protect_no_motion_a = 0.0;
    cfg.protect_no_motion_periods = 0;
    CHECK(ctl_check_config(&cfg, 0) != 0);
    cfg.protect_no_motion_periods = 65536;
    CHECK(ctl_check_config(&cfg, 0) != 0);
    cfg.protect_no_motion_periods = 1;
    cfg.protect_vdc_min_v = 6553.5;
    CHECK(ctl_check_config(&cfg, 0) != 0);
    cfg.protect_vdc_min_v = 0.0;
    cfg.protect_vdc_max_v = -1.0;
    CHECK(ctl_check_config(&cfg, 0) != 0);
}

/* the fault code the sample latches on a freshly configured controller */
static int first_fault(const ctl_config_t *cfg, ctl_sample_t s)
{
    static ctl_t ctl;
    const char *why = 0;
    CHECK(ctl_configure(&ctl, cfg, &why) == 0);
    return ctl_protect(&ctl, &s);
}

static void test_protection_checks(void)
{
    static ctl_t ctl;
    ctl_config_t cfg;
    ctl_sample_t s;
    const char *why = 0;
    int k;
    protect_config(&cfg);
    cfg.protect_overcurrent_a = 25.0;    /* 1024 codes */
    /* over-current: a code at the level does not trip, one above does, on each phase */
    CHECK(first_fault(&cfg, cur_sample(0, 1024, 0, 0)) == CTL_FAULT_NONE);
    CHECK(first_fault(&cfg, cur_sample(0, -1024, 0, 0)) == CTL_FAULT_NONE);
    CHECK(first_fault(&cfg, cur_sample(0, 1025, 0, 0)) == CTL_FAULT_OVERCURRENT);
    CHECK(first_fault(&cfg, cur_sample(0, 0, -1025, 0)) == CTL_FAULT_OVERCURRENT);
    CHECK(first_fault(&cfg, cur_sample(0, 600, 424, 0)) == CTL_FAULT_NONE);   /* c: 1024 */
    CHECK(first_fault(&cfg, cur_sample(0, 600, 425, 0)) == CTL_FAULT_OVERCURRENT);
    CHECK(first_fault(&cfg, cur_sample(0, -600, -425, 0)) == CTL_FAULT_OVERCURRENT);
    /* the DC link: under below ceil(10 V_min), over above floor(10 V_max) */
    protect_config(&cfg);
    cfg.protect_vdc_min_v = 300.01;      /* 3001 */
    cfg.protect_vdc_max_v = 600.07;      /* 6000 */
    CHECK(first_fault(&cfg, cur_sample(0, 0, 0, 3001)) == CTL_FAULT_NONE);
    CHECK(first_fault(&cfg, cur_sample(0, 0, 0, 3000)) == CTL_FAULT_UNDERVOLTAGE);
    CHECK(first_fault(&cfg, cur_sample(0, 0, 0, 6000)) == CTL_FAULT_NONE);
    CHECK(first_fault(&cfg, cur_sample(0, 0, 0, 6001)) == CTL_FAULT_OVERVOLTAGE);
    /* the order: over-current before under-voltage before over-voltage before no motion */
    protect_config(&cfg);
    cfg.protect_overcurrent_a = 25.0;
    cfg.protect_vdc_min_v = 600.0;       /* V_min above V_max: both trip at 550 V */
    cfg.protect_vdc_max_v = 500.0;
    CHECK(first_fault(&cfg, cur_sample(0, 1025, 0, 5500)) == CTL_FAULT_OVERCURRENT);
    CHECK(first_fault(&cfg, cur_sample(0, 1024, 0, 5500)) == CTL_FAULT_UNDERVOLTAGE);
    cfg.protect_vdc_min_v = 0.0;
    CHECK(first_fault(&cfg, cur_sample(0, 1024, 0, 5500)) == CTL_FAULT_OVERVOLTAGE);
    /* no motion: 3 samples of current above 204 codes after the first, count unchanged */
    protect_config(&cfg);
    cfg.protect_no_motion_a = 5.0;       /* 204 codes */
    cfg.protect_no_motion_periods = 3;
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0);
    for (k = 0; k < 3; k++) {            /* still 0, 1, 2 */
        s = cur_sample(7, 205, 0, 0);
        CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE && ctl.prot_still == k);
    }
    s = cur_sample(7, 0, 0, 0);          /* no current: starts again */
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE && ctl.prot_still == 0);
    s = cur_sample(7, 204, 0, 0);        /* at the level: not above */
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE && ctl.prot_still == 0);
    s = cur_sample(7, 0, -205, 0);
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE && ctl.prot_still == 1);
    s = cur_sample(8, 0, -205, 0);       /* it moved: starts again */
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE && ctl.prot_still == 0);
    s = cur_sample(8, 0, -205, 0);
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE && ctl.prot_still == 1);
    s = cur_sample(8, 0, -205, 0);
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE && ctl.prot_still == 2);
    s = cur_sample(8, 0, -205, 0);       /* the 3rd: trips in this sample */
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NO_MOTION && ctl.fault == CTL_FAULT_NO_MOTION);
    /* latched: any later sample gets the code, nothing else changes */
    s = cur_sample(100, 0, 0, 5400);
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NO_MOTION && ctl.prot_count == 8);
    /* RESET clears the fault, the count of samples without motion and the count memory */
    ctl_reset(&ctl);
    CHECK(ctl.fault == 0 && ctl.prot_still == 0 && ctl.prot_have == 0);
    s = cur_sample(8, 0, -205, 0);       /* the first sample after RESET has no previous */
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE && ctl.prot_still == 0);
    /* periods = 1: the second sample trips */
    cfg.protect_no_motion_periods = 1;
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0);
    s = cur_sample(-3, 205, 0, 0);
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE);
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NO_MOTION);
    /* a sample the over-current check trips returns before the count memory is updated */
    cfg.protect_overcurrent_a = 25.0;
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0);
    s = cur_sample(5, 1025, 0, 0);
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_OVERCURRENT && ctl.prot_have == 0);
    /* the count memory follows the samples with the no-motion check off too */
    protect_config(&cfg);
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0);
    s = cur_sample(42, 0, 0, 0);
    CHECK(ctl_protect(&ctl, &s) == CTL_FAULT_NONE && ctl.prot_have && ctl.prot_count == 42);
}

/* one complete sample over the protocol; the ACTUATION's state, flags, horizon */
static void psample(pfw_t *p, uint16_t seq, int32_t count, int32_t ca, int32_t cb,
                    uint16_t vdc_dv, unsigned status, int *state, int *flags, int *horizon)
{
    unsigned before = sent_count;
    send_sample(p, seq, count, ca, cb, vdc_dv, status);
    CHECK(sent_count == before + 1 && sent_id == PFW_ACTUATION);
    CHECK((sent_payload[0] | (sent_payload[1] << 8)) == seq);
    *state = sent_payload[2];
    *flags = sent_payload[3];
    *horizon = sent_payload[4] | (sent_payload[5] << 8);
}

static void set_f64(pfw_t *p, unsigned pid, double v)
{
    pm_byte b[8];
    put_f64(b, v);
    send_frame(p, PFW_PARAM_SET_BASE + pid, b);
}

static void set_u16(pfw_t *p, unsigned pid, uint32_t v)
{
    pm_byte b[8] = {0};
    b[0] = (pm_byte)(v & 0xFF);
    b[1] = (pm_byte)((v >> 8) & 0xFF);
    b[2] = (pm_byte)((v >> 16) & 0xFF);
    send_frame(p, PFW_PARAM_SET_BASE + pid, b);
}

static void control(pfw_t *p, unsigned cmd)
{
    pm_byte b[8] = {0};
    b[0] = (pm_byte)cmd;
    send_frame(p, PFW_CONTROL, b);
}

static int nacked(unsigned pid, int reason)
{
    return sent_id == PFW_NACK && sent_payload[0] == PFW_PARAM_SET_BASE + pid
        && sent_payload[1] == pid && sent_payload[2] == reason;
}

static double got_f64(void)
{
    uint64_t u = 0;
    double d;
    int k;
    for (k = 0; k < 8; k++)
        u |= (uint64_t)sent_payload[k] << (8 * k);
    memcpy(&d, &u, 8);
    return d;
}

static void test_protection_protocol(void)
{
    static ctl_t ctl;
    static pfw_t p;
    ctl_config_t cfg;
    pm_byte b[8] = {0};
    const char *why = 0;
    int state, flags, horizon, k;
    uint32_t computed, periods;
    protect_config(&cfg);
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0);
    pfw_init(&p, &ctl, capture, 0, 0);
    /* power-on values of the five parameters */
    for (k = PFW_PARAM_OC_TRIP; k <= PFW_PARAM_VDC_MAX; k++) {
        b[0] = (pm_byte)k;
        send_frame(&p, PFW_PARAM_GET, b);
        CHECK(sent_id == PFW_PARAM_VALUE_BASE + (unsigned)k);
        if (k == PFW_PARAM_STILL_PERIODS)
            CHECK(sent_payload[0] == 20 && sent_payload[1] == 0 && sent_payload[2] == 0);
        else
            CHECK(got_f64() == 0.0 && sent_payload[7] == 0);     /* +0.0 */
    }
    /* refusals: out of range, NaN / inf, bytes beyond a u16; the staged value kept */
    set_f64(&p, PFW_PARAM_OC_TRIP, -1.0);
    CHECK(nacked(PFW_PARAM_OC_TRIP, PFW_NACK_OUT_OF_RANGE));
    set_f64(&p, PFW_PARAM_OC_TRIP, 20001.0);
    CHECK(nacked(PFW_PARAM_OC_TRIP, PFW_NACK_OUT_OF_RANGE));
    set_f64(&p, PFW_PARAM_STILL_CURRENT, NAN);
    CHECK(nacked(PFW_PARAM_STILL_CURRENT, PFW_NACK_BAD_VALUE));
    set_f64(&p, PFW_PARAM_VDC_MIN, INFINITY);
    CHECK(nacked(PFW_PARAM_VDC_MIN, PFW_NACK_BAD_VALUE));
    set_f64(&p, PFW_PARAM_VDC_MAX, 6553.0001);
    CHECK(nacked(PFW_PARAM_VDC_MAX, PFW_NACK_OUT_OF_RANGE));
    set_u16(&p, PFW_PARAM_STILL_PERIODS, 0);
    CHECK(nacked(PFW_PARAM_STILL_PERIODS, PFW_NACK_OUT_OF_RANGE));
    set_u16(&p, PFW_PARAM_STILL_PERIODS, 65536);
    CHECK(nacked(PFW_PARAM_STILL_PERIODS, PFW_NACK_OUT_OF_RANGE));
    CHECK(p.staged.protect_no_motion_periods == 20 && p.staged.protect_overcurrent_a == 0.0);
    /* accepted at the ends of the ranges, read back as staged */
    set_f64(&p, PFW_PARAM_VDC_MAX, 6553.0);
    CHECK(sent_id == PFW_PARAM_VALUE_BASE + PFW_PARAM_VDC_MAX && got_f64() == 6553.0);
    set_u16(&p, PFW_PARAM_STILL_PERIODS, 65535);
    CHECK(sent_id == PFW_PARAM_VALUE_BASE + PFW_PARAM_STILL_PERIODS
          && sent_payload[0] == 0xFF && sent_payload[1] == 0xFF);
    /* the run's settings: over-current 25 A (1024 codes), under-voltage 300 V, over-
       voltage 600 V, no motion above 5 A (204 codes) for 2 samples */
    set_f64(&p, PFW_PARAM_OC_TRIP, 25.0);
    set_f64(&p, PFW_PARAM_STILL_CURRENT, 5.0);
    set_u16(&p, PFW_PARAM_STILL_PERIODS, 2);
    set_f64(&p, PFW_PARAM_VDC_MIN, 300.0);
    set_f64(&p, PFW_PARAM_VDC_MAX, 600.0);
    control(&p, PFW_CMD_COMMIT);
    CHECK(sent_id == PFW_COMMITTED && sent_payload[0] == 7);
    CHECK(ctl.prot_oc_codes == 1024 && ctl.prot_still_n == 2 && ctl.prot_vmin_dv == 3000);
    b[0] = PFW_PARAM_OC_TRIP;
    send_frame(&p, PFW_PARAM_GET, b);
    CHECK(got_f64() == 25.0);
    /* over-current: the limit computes, above it V0 + ACT_FAULT + code 1, latched
       (ctl_step no longer run) */
    psample(&p, 0, 0, 1024, 0, 5400, 0, &state, &flags, &horizon);
    CHECK(flags == 0 && horizon == 3 && p.stats.computed == 1);
    psample(&p, 1, 1, 1025, 0, 5400, 0, &state, &flags, &horizon);
    CHECK(state == 0 && flags == PFW_ACT_FAULT && horizon == PFW_FAULT_OVERCURRENT);
    computed = p.stats.computed;
    periods = ctl.periods;
    CHECK(computed == 1 && ctl.fault == CTL_FAULT_OVERCURRENT);
    for (k = 2; k < 5; k++) {            /* harmless samples: still the fault */
        psample(&p, (uint16_t)k, k, 0, 0, 5400, 0, &state, &flags, &horizon);
        CHECK(state == 0 && flags == PFW_ACT_FAULT && horizon == PFW_FAULT_OVERCURRENT);
    }
    CHECK(p.stats.computed == computed && ctl.periods == periods);
    CHECK(p.stats.fault_answers == 4);
    /* a re-sent period gets the fault answer again */
    memset(b, 0, 8);
    b[0] = 4;
    send_frame(&p, PFW_SENSOR_CUR, b);
    CHECK(sent_id == PFW_ACTUATION && sent_payload[3] == PFW_ACT_FAULT
          && sent_payload[4] == PFW_FAULT_OVERCURRENT);
    /* SENSE_TRIPPED: code 5 whatever was latched before */
    psample(&p, 5, 5, 0, 0, 5400, PFW_SENSE_TRIPPED, &state, &flags, &horizon);
    CHECK(state == 0 && flags == PFW_ACT_FAULT && horizon == PFW_FAULT_BENCH_TRIP);
    psample(&p, 6, 6, 0, 0, 5400, 0, &state, &flags, &horizon);
    CHECK(state == 0 && flags == PFW_ACT_FAULT && horizon == PFW_FAULT_BENCH_TRIP);
    /* RESET: running again */
    control(&p, PFW_CMD_RESET);
    CHECK(ctl.fault == 0 && p.fault == 0);
    psample(&p, 0, 0, 0, 0, 5400, 0, &state, &flags, &horizon);
    CHECK(flags == 0 && horizon == 3 && p.stats.computed == computed + 1);
    /* under-voltage at 299.9 V, over-voltage at 600.1 V (each after a RESET) */
    psample(&p, 1, 0, 0, 0, 3000, 0, &state, &flags, &horizon);
    CHECK(flags == 0);
    psample(&p, 2, 0, 0, 0, 2999, 0, &state, &flags, &horizon);
    CHECK(state == 0 && flags == PFW_ACT_FAULT && horizon == PFW_FAULT_UNDERVOLTAGE);
    control(&p, PFW_CMD_RESET);
    psample(&p, 0, 0, 0, 0, 6000, 0, &state, &flags, &horizon);
    CHECK(flags == 0);
    psample(&p, 1, 0, 0, 0, 6001, 0, &state, &flags, &horizon);
    CHECK(state == 0 && flags == PFW_ACT_FAULT && horizon == PFW_FAULT_OVERVOLTAGE);
    /* no motion: the encoder stuck at 77 with 205 codes: samples 0, 1 compute, 2 trips */
    control(&p, PFW_CMD_RESET);
    for (k = 0; k < 3; k++) {
        psample(&p, (uint16_t)k, 77, 0, 205, 5400, 0, &state, &flags, &horizon);
        CHECK(k < 2 ? flags == 0 : (state == 0 && flags == PFW_ACT_FAULT
                                    && horizon == PFW_FAULT_NO_MOTION));
    }
    /* the bench trip alone: code 5 (it used to send the last horizon) */
    control(&p, PFW_CMD_RESET);
    psample(&p, 0, 0, 0, 0, 5400, PFW_SENSE_TRIPPED, &state, &flags, &horizon);
    CHECK(state == 0 && flags == PFW_ACT_FAULT && horizon == PFW_FAULT_BENCH_TRIP);
    /* COMMIT also clears a latched fault (it leaves the controller in its RESET state) */
    control(&p, PFW_CMD_RESET);
    psample(&p, 0, 0, 2000, 0, 5400, 0, &state, &flags, &horizon);
    CHECK(horizon == PFW_FAULT_OVERCURRENT && ctl.fault != 0);
    control(&p, PFW_CMD_COMMIT);
    CHECK(sent_id == PFW_COMMITTED && ctl.fault == 0);
}

static void test_config_errors(void)
{
    static ctl_t ctl;
    ctl_config_t cfg;
    const char *why = 0;
    ctl_default_config(&cfg);
    cfg.lambda_omega = 0.0;
    cfg.lambda_i = 0.0;
    CHECK(ctl_configure(&ctl, &cfg, &why) != 0 && why != 0);
    ctl_default_config(&cfg);
    cfg.n2 = 0;
    CHECK(ctl_configure(&ctl, &cfg, &why) != 0);
    ctl_default_config(&cfg);
    cfg.kind = CTL_MPSC;
    CHECK(ctl_configure(&ctl, &cfg, &why) == 0 && ctl.n2 == 1 && ctl.horizon == 1);
}

int main(void)
{
    test_framing();
    test_f64();
    test_fixed_helpers();
    test_protocol();
    test_config_errors();
    test_protection_levels();
    test_protection_checks();
    test_protection_protocol();
    printf("%s unit tests (%s build): %s\n", PFW_FW_NAME, PM_NUMERIC_NAME,
           failures ? "FAILED" : "ok");
    return failures ? 1 : 0;
}
