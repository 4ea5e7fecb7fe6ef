/*
 * main.c - the processor-in-the-loop (PIL) main of the reference firmware: the same
 * src/ (controller, protocol) as the host SIL build, bare metal on a Cortex-M4F
 * (STM32F405 as QEMU's netduinoplus2 models it), talking to the bench over USART1.
 *
 * It does what firmware/host/main.c does, without an OS: power-on defaults
 * (ctl_default_config), every setting over the wire (protocol v2 PARAM_SET), the
 * received bytes fed to pfw_feed, the answers framed and written to the UART.
 *
 * Loop time. pfw_clock_fn is called only around ctl_step (protocol.c compute()). Under
 * `-icount shift=0` a SysTick tick is 1000/168 guest instructions, and the clock returns
 * the time those instructions take on the MCU this build stands for: PIL_MCU_HZ
 * (170 MHz, a motor-control Cortex-M4F such as the STM32G474) at one cycle per
 * instruction. ACTUATION's loop time (0.1 µs) is therefore instructions / 170 MHz, and
 * the bench's `loop_time_dut_*` figures convert back to instructions (x 170 per µs;
 * hil/targets/pil_build.py). The exact per-step instruction counts (sum, max, min over the session)
 * go to the semihosting console at the end, with the protocol counters.
 *
 * Exit (QEMU's exit status, through semihosting): 0 CONTROL STOP, 4 no byte for
 * PIL_IDLE_TIMEOUT_S (30 s) of virtual time, 6 a fault.
 */
#include <stdint.h>

#include "board.h"
#include "controller.h"
#include "protocol.h"

#ifndef PIL_MCU_HZ
#define PIL_MCU_HZ 170000000u
#endif
#ifndef PIL_IDLE_TIMEOUT_S
#define PIL_IDLE_TIMEOUT_S 30u
#endif

/* MCU ns = ticks x 1e9/SYSTICK_HZ (instructions) x 1e9/MCU_HZ, as a reduced fraction:
   168 MHz and 170 MHz give 1e18 / 2.856e16 = 12500 / 357 */
#if PIL_SYSTICK_HZ == 168000000u && PIL_MCU_HZ == 170000000u
#define NS_NUM 12500u
#define NS_DEN 357u
#elif PIL_SYSTICK_HZ == 25000000u && PIL_MCU_HZ == 170000000u
#define NS_NUM 4000u                       /* 1e18 / 4.25e15 = 4000 / 17 */
#define NS_DEN 17u
#else
#error "set NS_NUM/NS_DEN for this PIL_SYSTICK_HZ and PIL_MCU_HZ"
#endif

typedef struct {
    uint32_t calls;
    uint64_t t0;
    uint64_t sum_ticks;               /* over every ctl_step */
    uint32_t max_ticks, min_ticks;
} pil_clock_t;

static uint32_t pil_clock_ns(void *user)
{
    pil_clock_t *c = (pil_clock_t *)user;
    uint64_t t = board_ticks();
    if (c->calls++ & 1u) {            /* the second call: after ctl_step */
        uint64_t d = t - c->t0;
        uint32_t d32 = d > 0xFFFFFFFFu ? 0xFFFFFFFFu : (uint32_t)d;
        c->sum_ticks += d;
        if (d32 > c->max_ticks)
            c->max_ticks = d32;
        if (d32 < c->min_ticks)
            c->min_ticks = d32;
    } else {
        c->t0 = t;
    }
    return (uint32_t)(t * NS_NUM / NS_DEN);
}

static void pil_send(void *user, unsigned id, const pm_byte payload[8])
{
    pm_byte wire[PFW_WIRE_BYTES];
    uint8_t bytes[PFW_WIRE_BYTES];
    int n = pfw_frame_encode(id, payload, wire), k;
    (void)user;
    for (k = 0; k < n; k++)
        bytes[k] = (uint8_t)(wire[k] & 0xFFu);
    board_uart_write(bytes, (size_t)n);
}

/* --- the counters line (no printf: a few bytes of decimal formatting) --- */
static char line[640];
static unsigned line_len;

static void put_s(const char *s)
{
    while (*s && line_len + 1 < sizeof line)
        line[line_len++] = *s++;
    line[line_len] = '\0';
}

static void put_u(const char *name, uint64_t v)
{
    char d[24];
    int k = 0;
    put_s(" ");
    put_s(name);
    put_s("=");
    do {
        d[k++] = (char)('0' + (int)(v % 10u));
        v /= 10u;
    } while (v);
    while (k)
        put_s((char[2]){d[--k], '\0'});
}

/* instructions = ticks x 1e9 / PIL_SYSTICK_HZ (rounded) */
static uint64_t insns(uint64_t ticks)
{
    return (ticks * 1000000000u + PIL_SYSTICK_HZ / 2u) / PIL_SYSTICK_HZ;
}

static void print_stats(const pfw_t *p, const pil_clock_t *c, const char *why)
{
    const pfw_stats_t *s = &p->stats;
    line_len = 0;
    put_s("pmsm_fw (pil, " PM_NUMERIC_NAME "): ");
    put_s(why);
    put_s(";");
    put_u("periods", s->computed);
    put_u("resent", s->resent_answers);
    put_u("incomplete", s->incomplete_samples);
    put_u("frames", s->frames);
    put_u("crc_errors", s->crc_errors);
    put_u("framing_errors", s->framing_errors);
    put_u("unknown_ids", s->unknown_ids);
    put_u("overruns", s->overruns);
    put_u("hellos", s->hellos);
    put_u("resets", s->resets);
    put_u("param_sets", s->param_sets);
    put_u("commits", s->commits);
    put_u("nacks", s->nacks);
    put_u("rx_overruns", board_rx_overruns());
    put_u("step_insns_sum", s->computed ? insns(c->sum_ticks) : 0u);
    put_u("step_insns_max", s->computed ? insns(c->max_ticks) : 0u);
    put_u("step_insns_min", s->computed ? insns(c->min_ticks) : 0u);
    put_s("\n");
    board_console(line);
}

int main(void)
{
    static ctl_t ctl;
    static pfw_t proto;
    static pil_clock_t clock = {0, 0, 0, 0, 0xFFFFFFFFu};
    ctl_config_t cfg;
    const char *why = 0;
    uint64_t last_rx, idle_ticks = (uint64_t)PIL_IDLE_TIMEOUT_S * PIL_SYSTICK_HZ;

    board_init();
    ctl_default_config(&cfg);
    if (ctl_configure(&ctl, &cfg, &why) != 0) {
        board_console("pmsm_fw: error: the power-on configuration is refused\n");
        return 2;
    }
    pfw_init(&proto, &ctl, pil_send, pil_clock_ns, &clock);
    last_rx = board_ticks();
    for (;;) {
        uint8_t buf[128];
        pm_byte bytes[128];
        size_t n, k;
        board_wait();
        n = board_uart_take(buf, sizeof buf);
        if (n == 0) {
            if ((idle_ticks && board_ticks() - last_rx > idle_ticks)
                || board_link_silent_s() >= PIL_IDLE_TIMEOUT_S) {
                print_stats(&proto, &clock, "no frame for the idle timeout: bench gone");
                return 4;
            }
            continue;
        }
        last_rx = board_ticks();
        for (k = 0; k < n; k++)
            bytes[k] = buf[k];
        if (pfw_feed(&proto, bytes, n) == PFW_STOPPED) {
            print_stats(&proto, &clock, "CONTROL STOP");
            return 0;
        }
    }
}
