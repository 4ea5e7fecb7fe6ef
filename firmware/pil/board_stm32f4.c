/*
 * board_stm32f4.c - STM32F405 drivers for the PIL build: USART1, SysTick, NVIC,
 * semihosting. Register addresses from RM0090 (STM32F405/415 reference manual).
 */
#include "board.h"

#define REG(addr) (*(volatile uint32_t *)(addr))

/* RCC */
#define RCC_AHB1ENR REG(0x40023830u)
#define RCC_APB2ENR REG(0x40023844u)
/* USART1 */
#define USART1_SR REG(0x40011000u)
#define USART1_DR REG(0x40011004u)
#define USART1_BRR REG(0x40011008u)
#define USART1_CR1 REG(0x4001100Cu)
#define SR_RXNE (1u << 5)
#define SR_TXE (1u << 7)
#define SR_ORE (1u << 3)
#define CR1_UE (1u << 13)
#define CR1_TE (1u << 3)
#define CR1_RE (1u << 2)
#define CR1_RXNEIE (1u << 5)
#define USART1_IRQ 37u
/* NVIC, SysTick, SCB */
#define NVIC_ISER(n) REG(0xE000E100u + 4u * (n))
#define SYST_CSR REG(0xE000E010u)
#define SYST_RVR REG(0xE000E014u)
#define SYST_CVR REG(0xE000E018u)
#define SYST_RELOAD 0x00FFFFFFu

#define RX_SIZE 1024u                      /* a power of two */

static volatile uint8_t rx_buf[RX_SIZE];
static volatile uint32_t rx_head;          /* written by the ISR */
static uint32_t rx_tail;                   /* written by the main loop */
static volatile uint32_t rx_overruns;
static volatile uint32_t systick_wraps;

void USART1_IRQHandler(void)
{
    uint32_t sr = USART1_SR;
    if (sr & (SR_RXNE | SR_ORE)) {
        uint8_t b = (uint8_t)(USART1_DR & 0xFFu);   /* reading DR clears RXNE / ORE */
        uint32_t h = rx_head;
        if (h - rx_tail < RX_SIZE) {
            rx_buf[h & (RX_SIZE - 1u)] = b;
            rx_head = h + 1u;
        } else {
            rx_overruns++;
        }
    }
}

void SysTick_Handler(void)
{
    systick_wraps++;
}

void board_init(void)
{
    RCC_AHB1ENR |= 1u;                     /* GPIOA (PA9/PA10 on a real board) */
    RCC_APB2ENR |= 1u << 4;                /* USART1 */
    USART1_BRR = 0x2D9u;                   /* 115200 at 84 MHz APB2 (QEMU ignores it) */
    USART1_CR1 = CR1_UE | CR1_TE | CR1_RE | CR1_RXNEIE;
    NVIC_ISER(USART1_IRQ / 32u) = 1u << (USART1_IRQ % 32u);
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
#else
size_t board_uart_take(uint8_t *out, size_t max)
{
    size_t n = 0;
    uint32_t h = rx_head;
    while (rx_tail != h && n < max) {
        out[n++] = rx_buf[rx_tail & (RX_SIZE - 1u)];
        rx_tail++;
    }
    return n;
}

void board_wait(void)
{
    __asm__ volatile("cpsid i" ::: "memory");
    if (rx_head == rx_tail)
        __asm__ volatile("wfi" ::: "memory");   /* a pending IRQ wakes it even masked */
    __asm__ volatile("cpsie i" ::: "memory");
}

void board_uart_write(const uint8_t *data, size_t n)
{
    size_t k;
    for (k = 0; k < n; k++) {
        while (!(USART1_SR & SR_TXE))
            ;
        USART1_DR = data[k];
    }
}

unsigned board_link_silent_s(void)
{
    return 0;                              /* the idle timer runs on virtual time */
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

uint32_t board_rx_overruns(void)
{
    return rx_overruns;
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
