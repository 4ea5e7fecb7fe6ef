/*
 * protocol.h - the DUT side of the bench protocol, version 2 (docs/protocol.md), in
 * portable C99 with no OS calls: serial framing (COBS + CRC-16/CCITT-FALSE), the
 * message layouts (little-endian, assembled byte by byte), and the per-period state
 * machine of dsp_sim/process.py SimulatedDsp:
 *
 *   HELLO      -> IDENT (protocol 2, firmware "CFW0" float / "CFWQ" fixed, version 2.0),
 *                 IDENT_CAPS (every parameter of parameters.h, the 4 controllers),
 *                 IDENT_BUILD (PFW_BUILD_ID)
 *   PARAM_SET  (0x40 + id) -> check the value on its own, stage it, answer PARAM_VALUE
 *                 (0x60 + id) with the value staged, or NACK
 *   CONTROL COMMIT -> check the staged settings together (ctl_configure), apply them all
 *                 or none, leave the controller in its RESET state: COMMITTED, or NACK
 *                 naming the rule (IDENT_CAPS features bit 0, CAP_COMMIT)
 *   PARAM_GET  -> PARAM_VALUE of the value held (applied), or NACK (UNKNOWN_PARAM)
 *   CONTROL    RESET: forget controller state, stored sample, last seq; STOP: stop
 *   REFERENCE / TRUTH_* / SENSOR_POS / SENSOR_CUR: compute only a complete, in-order
 *              sample (REFERENCE [+ 4 TRUTH] before SENSOR_POS, SENSOR_CUR seq equal to
 *              that SENSOR_POS seq), answer one ACTUATION; a SENSOR_CUR with the seq of
 *              the last ACTUATION gets that ACTUATION again, without computing again.
 *              Each complete sample first goes through the drive protection
 *              (ctl_protect); a latched fault, or a sample with SENSE_TRIPPED, is answered
 *              V0 with ACT_FAULT and the fault code (PFW_FAULT_*) as the horizon, the
 *              controller not run, until CONTROL RESET.
 *
 * Transport-agnostic: the platform gives a `send` hook that receives (id, payload) and
 * frames it (serial: pfw_frame_encode) or puts it in a CAN mailbox (identifier
 * base + id), and an optional free-running nanosecond clock for the loop time.
 */
#ifndef PMSM_PROTOCOL_H
#define PMSM_PROTOCOL_H

#include "controller.h"
#include "parameters.h"

#define PFW_PROTOCOL_VERSION 2
#define PFW_FW_MAJOR 2
#define PFW_FW_MINOR 0
#ifdef PMSM_FIXED
#define PFW_FW_NAME "CFWQ"
#ifndef PFW_BUILD_ID
#define PFW_BUILD_ID "c99-q24"     /* IDENT_BUILD, at most 8 characters */
#endif
#else
#define PFW_FW_NAME "CFW0"
#ifndef PFW_BUILD_ID
#define PFW_BUILD_ID "c99-f64"
#endif
#endif

/* message ids */
#define PFW_HELLO 0x01
#define PFW_IDENT 0x02
#define PFW_CONTROL 0x03
#define PFW_PARAM_GET 0x04
#define PFW_NACK 0x05
#define PFW_IDENT_CAPS 0x06
#define PFW_IDENT_BUILD 0x07
#define PFW_COMMITTED 0x08
#define PFW_REFERENCE 0x10
#define PFW_TRUTH_THETA 0x11
#define PFW_TRUTH_OMEGA 0x12
#define PFW_TRUTH_ID 0x13
#define PFW_TRUTH_IQ 0x14
#define PFW_SENSOR_POS 0x18
#define PFW_SENSOR_CUR 0x19
#define PFW_ACTUATION 0x20

/* NACK reasons */
#define PFW_NACK_UNKNOWN_PARAM 1
#define PFW_NACK_UNSUPPORTED 2
#define PFW_NACK_OUT_OF_RANGE 3
#define PFW_NACK_BAD_VALUE 4
#define PFW_NACK_BUSY 5

#define PFW_CMD_RESET 1
#define PFW_CMD_STOP 2
#define PFW_CMD_COMMIT 3
#define PFW_CAP_COMMIT 0x01       /* IDENT_CAPS byte 5: settings staged, applied by COMMIT */
#define PFW_RULE_LAMBDAS_BOTH_ZERO 1
#define PFW_FLAG_LOCKSTEP 0x01
#define PFW_FLAG_TRUTH 0x02
#define PFW_ACT_OVERRUN 0x01
#define PFW_ACT_FAULT 0x02
#define PFW_SENSE_TRIPPED 0x01

/* fault codes (drivers/protocol.py FAULT_*, docs/protocol.md "Drive protection"): with
   PFW_ACT_FAULT set, ACTUATION's horizon field carries one of these; latched until
   CONTROL RESET. 1 ... 4 are the drive's own checks (controller.h enum ctl_fault,
   ctl_protect), 5 a sample the bench sent with SENSE_TRIPPED. */
#define PFW_FAULT_NONE 0
#define PFW_FAULT_OVERCURRENT 1   /* a measured phase current above oc_trip */
#define PFW_FAULT_NO_MOTION 2     /* current above still_current, the count unchanged for
                                     still_periods: encoder lost or rotor locked */
#define PFW_FAULT_UNDERVOLTAGE 3  /* the DC link below vdc_min */
#define PFW_FAULT_OVERVOLTAGE 4   /* the DC link above vdc_max */
#define PFW_FAULT_BENCH_TRIP 5    /* SENSE_TRIPPED: the plant's own protection tripped */

#define PFW_RAW_BYTES 11          /* id + 8 payload + CRC */
#define PFW_WIRE_BYTES 13         /* COBS + delimiter */
#define PFW_RX_MAX 64             /* longer runs without a delimiter are dropped */

/* feed()/handle() results */
#define PFW_OK 0
#define PFW_STOPPED 1             /* CONTROL STOP received: the session is over */

typedef struct {
    uint32_t frames;              /* valid frames received */
    uint32_t crc_errors;
    uint32_t framing_errors;      /* bad COBS, wrong length, empty packet, overlong run */
    uint32_t unknown_ids;
    uint32_t wrong_direction;     /* IDENT/ACTUATION received */
    uint32_t bad_commands;        /* CONTROL with a command other than RESET/STOP */
    uint32_t version_mismatch;    /* HELLO with another protocol version (still answered) */
    uint32_t incomplete_samples;  /* SENSOR_CUR of an incomplete or reordered sample */
    uint32_t resent_answers;      /* cached ACTUATION sent again */
    uint32_t computed;            /* periods computed */
    uint32_t overruns;            /* loop time > Ts */
    uint32_t hellos;
    uint32_t resets;
    uint32_t param_sets;          /* PARAM_SET accepted */
    uint32_t nacks;               /* PARAM_SET / PARAM_GET / COMMIT refused */
    uint32_t commits;             /* CONTROL COMMITs applied */
    uint32_t fault_answers;       /* samples answered V0 + ACT_FAULT (not computed) */
} pfw_stats_t;

typedef void (*pfw_send_fn)(void *user, unsigned id, const pm_byte payload[8]);
typedef uint32_t (*pfw_clock_fn)(void *user);    /* free-running ns counter (wraps) */

typedef struct {
    ctl_t *ctl;
    pfw_send_fn send;
    pfw_clock_fn clock_ns;        /* may be 0: loop time reported as 0 */
    void *user;
    /* session */
    uint32_t ts_ns;
    int truth_expected;
    int fault;                    /* SENSE_TRIPPED seen: V0 + ACT_FAULT, code
                                     PFW_FAULT_BENCH_TRIP, until RESET (the drive's own
                                     faults are latched in ctl_t, ctl_protect) */
    /* configuration: PARAM_SETs since the last COMMIT / RESET / HELLO, applied by COMMIT */
    ctl_config_t staged;
    unsigned staged_n;
    /* sample assembly */
    int have_ref;
    unsigned truth_seen;          /* bit k: TRUTH id 0x11 + k arrived */
    int pos_ok;
    int pos_seq_valid;
    uint16_t pos_seq;
    int pos_tripped;
    int have_raw_count;
    uint32_t raw_count;
    int64_t count;                /* multi-turn count: sum of modular 32-bit differences */
    ctl_sample_t sample;
    /* answer cache */
    int have_last;
    uint16_t last_seq;
    pm_byte last_payload[8];
    ctl_output_t last_out;
    uint32_t last_loop_ns;
    /* serial receive buffer */
    pm_byte rx[PFW_RX_MAX];
    size_t rx_len;
    pfw_stats_t stats;
} pfw_t;

/* crc16_ccitt_false("123456789") == 0x29B1 */
uint16_t pfw_crc16(const pm_byte *data, size_t len);
int pfw_cobs_decode(const pm_byte *in, size_t n, pm_byte *out, size_t out_max);
/* one packet (no delimiter) -> id + payload: 0 ok, -1 framing error, -2 CRC error */
int pfw_frame_decode(const pm_byte *pkt, size_t n, unsigned *id, pm_byte payload[8]);
/* id + payload -> out[13] = COBS(id | payload | CRC LE) | 0x00; returns 13 */
int pfw_frame_encode(unsigned id, const pm_byte payload[8], pm_byte out[PFW_WIRE_BYTES]);

void pfw_init(pfw_t *p, ctl_t *ctl, pfw_send_fn send, pfw_clock_fn clock_ns, void *user);
/* serial: feed received bytes; PFW_STOPPED once CONTROL STOP was handled (the rest of
   `data` is not processed) */
int pfw_feed(pfw_t *p, const pm_byte *data, size_t n);
/* one decoded message (CAN: id = identifier - base); PFW_OK or PFW_STOPPED */
int pfw_handle(pfw_t *p, unsigned id, const pm_byte payload[8]);

#endif /* PMSM_PROTOCOL_H */
