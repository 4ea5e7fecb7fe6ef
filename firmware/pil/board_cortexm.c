/*
 * board_cortexm.c - what every Cortex-M board of the PIL build shares: SysTick as the
 * instruction clock (a core peripheral, at the same address on every Cortex-M),
 * semihosting (console, exit status) and the bench link through semihosting host-file
 * I/O (-DPIL_LINK_SEMIHOSTING). The board files add their clock source and, for a
 * USART link, the UART driver: board_stm32f4.c, board_mps2_an500.c.
 */
#include "board.h"

#define REG(addr) (*(volatile uint32_t *)(addr))
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define SYST_RELOAD 0x00FFFFFFu

static volatile uint32_t systick_wraps;

void SysTick_Handler(void)
{
    systick_wraps++;
}

void board_systick_start(void)
{
    SYST_RVR = SYST_RELOAD;
    SYST_CVR = 0u;
    SYST_CSR = 7u;                         /* core clock, wrap interrupt, enable */
}

static int semihost(int op, const void *arg);

#ifdef PIL_LINK_SEMIHOSTING
/* The bench link through semihosting host-file I/O instead of USART1: QEMU opens the
   pty whose path is the semihosting command line (-semihosting-config arg=PATH) and
   SYS_READ / SYS_WRITE move a whole period's bytes per call, where the one-byte USART
   moves one byte per QEMU main-loop iteration. */
static int link_fd = -1;
/* reads in a row that returned nothing: the bench sets the pty to return after 1 s of
   silence (VMIN 0, VTIME 10: hil/targets/pil_build.py), so this counts host seconds */
static unsigned silent_reads;

static void link_open(void)
{
    static char path[128];
    uint32_t cmd[2], open_args[3];
    size_t n = 0;
    cmd[0] = (uint32_t)(uintptr_t)path;
    cmd[1] = sizeof path;
    if (semihost(0x15, cmd) != 0)          /* SYS_GET_CMDLINE */
        board_exit(3);
    while (n < sizeof path && path[n] && path[n] != ' ')
        n++;
    path[n < sizeof path ? n : sizeof path - 1] = '\0';
    open_args[0] = (uint32_t)(uintptr_t)path;
    open_args[1] = 3u;                     /* "r+b" */
    open_args[2] = (uint32_t)n;
    link_fd = semihost(0x01, open_args);   /* SYS_OPEN */
    if (link_fd < 0)
        board_exit(3);
}

size_t board_uart_take(uint8_t *out, size_t max)
{
    uint32_t args[3];
    int left;
    if (link_fd < 0)
        link_open();
    args[0] = (uint32_t)link_fd;
    args[1] = (uint32_t)(uintptr_t)out;
    args[2] = (uint32_t)max;
    left = semihost(0x06, args);           /* SYS_READ: returns the bytes NOT read */
    if (left < 0 || (size_t)left >= max) {
        silent_reads++;
        return 0;
    }
    silent_reads = 0;
    return max - (size_t)left;
}

unsigned board_link_silent_s(void)
{
    return silent_reads;
}

void board_wait(void)
{
}

void board_uart_write(const uint8_t *data, size_t n)
{
    uint32_t args[3];
    if (link_fd < 0)
        link_open();
    args[0] = (uint32_t)link_fd;
    args[1] = (uint32_t)(uintptr_t)data;
    args[2] = (uint32_t)n;
    semihost(0x05, args);                  /* SYS_WRITE */
}
#endif


uint64_t board_ticks(void)
{
    uint32_t w1, w2, cv;
    do {
        w1 = systick_wraps;
        cv = SYST_CVR;
        w2 = systick_wraps;
    } while (w1 != w2);
    /* a wrap that is pending but not yet taken: COUNTFLAG is not used (reading CSR
       clears it); the counter just reloaded when cv is close to RELOAD */
    return (uint64_t)w1 * (SYST_RELOAD + 1u) + (SYST_RELOAD - cv);
}

static int semihost(int op, const void *arg)
{
    register int r0 __asm__("r0") = op;
    register const void *r1 __asm__("r1") = arg;
    __asm__ volatile("bkpt 0xAB" : "+r"(r0) : "r"(r1) : "memory");
    return r0;
}

void board_console(const char *text)
{
    semihost(0x04, text);                  /* SYS_WRITE0 */
}

void board_exit(int status)
{
    uint32_t block[2];
    block[0] = 0x20026u;                   /* ADP_Stopped_ApplicationExit */
    block[1] = (uint32_t)status;
    semihost(0x20, block);                 /* SYS_EXIT_EXTENDED */
    semihost(0x18, (const void *)0x20026u);  /* SYS_EXIT, should the above return */
    for (;;)
        __asm__ volatile("wfi");
}
