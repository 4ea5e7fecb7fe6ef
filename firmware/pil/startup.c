/*
 * startup.c - reset handler and vector table of the PIL build (Cortex-M4F or M7): copy .data,
 * zero .bss, give the FPU to the code (CP10/CP11), call main. A fault ends QEMU with
 * status 6 and a line on the semihosting console (a board would reset).
 */
#include <stdint.h>

#include "board.h"

extern uint32_t _sidata, _sdata, _edata, _sbss, _ebss, _estack;
int main(void);
void Reset_Handler(void);
void USART1_IRQHandler(void);
void SysTick_Handler(void);

static void Fault_Handler(void)
{
    board_console("pmsm_fw: fault (hard fault, memory, bus or usage fault)\n");
    board_exit(6);
}

static void Default_Handler(void)
{
    board_console("pmsm_fw: unexpected interrupt\n");
    board_exit(6);
}

#define SCB_CPACR (*(volatile uint32_t *)0xE000ED88u)

void Reset_Handler(void)
{
    uint32_t *src = &_sidata, *dst = &_sdata;
    while (dst < &_edata)
        *dst++ = *src++;
    for (dst = &_sbss; dst < &_ebss;)
        *dst++ = 0u;
    SCB_CPACR |= 0xFu << 20;               /* CP10, CP11 full access */
    __asm__ volatile("dsb\n\tisb" ::: "memory");
    board_exit(main());
}

typedef void (*vector_t)(void);

/* 16 core exceptions + 82 interrupts (the STM32F405's; USART1 is IRQ 37 there) */
__attribute__((section(".isr_vector"), used))
const vector_t vector_table[16 + 82] = {
    (vector_t)(uintptr_t)&_estack,
    Reset_Handler,
    Fault_Handler,                         /* NMI */
    Fault_Handler,                         /* HardFault */
    Fault_Handler,                         /* MemManage */
    Fault_Handler,                         /* BusFault */
    Fault_Handler,                         /* UsageFault */
    0, 0, 0, 0,
    Default_Handler,                       /* SVCall */
    Default_Handler,                       /* DebugMon */
    0,
    Default_Handler,                       /* PendSV */
    SysTick_Handler,
#ifdef BOARD_USART1_IRQ
    [16 + BOARD_USART1_IRQ] = USART1_IRQHandler,
#endif
};
