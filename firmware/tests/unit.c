/*
 * unit.c - C unit tests of the reference firmware (make check): framing against the
 * worked example of docs/protocol.md, binary64 decoding, the fixed-point helpers and
 * trigonometry, the 32-bit encoder unwrap and the cached re-answer of the protocol.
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

static void sample(pfw_t *p, uint16_t seq, int32_t count)
{
    pm_byte b[8] = {0};
    uint32_t c = (uint32_t)count;
    put_f64(b, 0.0);
    send_frame(p, PFW_REFERENCE, b);
    memset(b, 0, 8);
    b[0] = (pm_byte)(seq & 0xFF);
    b[1] = (pm_byte)(seq >> 8);
    b[2] = (pm_byte)(c & 0xFF);
    b[3] = (pm_byte)((c >> 8) & 0xFF);
    b[4] = (pm_byte)((c >> 16) & 0xFF);
    b[5] = (pm_byte)((c >> 24) & 0xFF);
    send_frame(p, PFW_SENSOR_POS, b);
    memset(b, 0, 8);
    b[0] = (pm_byte)(seq & 0xFF);
    b[1] = (pm_byte)(seq >> 8);
    b[2] = 0x00;
    b[3] = 0x08;                         /* 2048 = 0 A */
    b[4] = 0x00;
    b[5] = 0x08;
    b[6] = (pm_byte)(5400 & 0xFF);
    b[7] = (pm_byte)(5400 >> 8);
    send_frame(p, PFW_SENSOR_CUR, b);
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
    printf("%s unit tests (%s build): %s\n", PFW_FW_NAME, PM_NUMERIC_NAME,
           failures ? "FAILED" : "ok");
    return failures ? 1 : 0;
}
