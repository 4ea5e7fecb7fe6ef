/*
 * board_stm32f4.c - STM32F405 drivers for the PIL build (QEMU netduinoplus2, Cortex-M4F):
 * USART1 and its interrupt, the bench link unless built with -DPIL_LINK_SEMIHOSTING
 * (board_cortexm.c has that one, SysTick and semihosting). Register addresses from
 * RM0090 (STM32F405/415 reference manual).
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
/* NVIC */
#define NVIC_ISER(n) REG(0xE000E100u + 4u * (n))

#define RX_SIZE 1024u                      /* a power of two */

static volatile uint8_t rx_buf[RX_SIZE];
static volatile uint32_t rx_head;          /* written by the ISR */
static uint32_t rx_tail;                   /* written by the main loop */
static volatile uint32_t rx_overruns;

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

void board_init(void)
{
    RCC_AHB1ENR |= 1u;                     /* GPIOA (PA9/PA10 on a real board) */
    RCC_APB2ENR |= 1u << 4;                /* USART1 */
    USART1_BRR = 0x2D9u;                   /* 115200 at 84 MHz APB2 (QEMU ignores it) */
    USART1_CR1 = CR1_UE | CR1_TE | CR1_RE | CR1_RXNEIE;
    NVIC_ISER(USART1_IRQ / 32u) = 1u << (USART1_IRQ % 32u);
    board_systick_start();
}

#ifndef PIL_LINK_SEMIHOSTING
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

uint32_t board_rx_overruns(void)
{
    return rx_overruns;
}
