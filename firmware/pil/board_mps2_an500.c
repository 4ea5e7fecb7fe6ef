/*
 * board_mps2_an500.c - ARM's MPS2 board with the AN500 FPGA image (a Cortex-M7 with the
 * double-precision FPv5 FPU), as QEMU's `mps2-an500` machine models it: for the float
 * build, whose binary64 arithmetic runs on the FPU here where the M4F calls libgcc's
 * software routines. Its only bench link is semihosting (board_cortexm.c); SysTick runs
 * on the board's 25 MHz system clock.
 */
#include "board.h"

#ifndef PIL_LINK_SEMIHOSTING
#error "board_mps2_an500.c has no UART driver: build it with -DPIL_LINK_SEMIHOSTING"
#endif

void board_init(void)
{
    board_systick_start();
}

uint32_t board_rx_overruns(void)
{
    return 0u;                             /* no receive interrupt: nothing to overrun */
}
