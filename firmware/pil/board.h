/*
 * board.h - the processor-in-the-loop (PIL) platform layer: the reference firmware
 * bare metal on a Cortex-M board as QEMU models it. Two boards:
 *
 *   STM32F405 (Cortex-M4F, QEMU `netduinoplus2`, board_stm32f4.c, the default)
 *     USART1 (0x40011000)  the bench link: RX by interrupt into a ring buffer, TX
 *                          polled; or, built with -DPIL_LINK_SEMIHOSTING, the same bytes
 *                          through semihosting host-file I/O on the bench's pty (SYS_READ
 *                          of a whole period per call: QEMU's USART model takes one byte
 *                          per main-loop turn, 20-25 us each; docs/firmware.md)
 *     SysTick              at the core clock (168 MHz)
 *   MPS2 AN500 (Cortex-M7 with a double-precision FPU, QEMU `mps2-an500`,
 *   board_mps2_an500.c, -DPIL_BOARD_MPS2_AN500)
 *     semihosting link only; SysTick at the board's 25 MHz system clock
 *
 * Both (board_cortexm.c): SysTick as a free-running tick counter extended to 64 bits by
 * its wrap interrupt (the loop-time clock and the idle timer); semihosting for the exit
 * status and one line of counters at the end (QEMU -semihosting-config
 * enable=on,target=native).
 *
 * Under `qemu-system-arm -icount shift=0` one guest instruction is one nanosecond of
 * virtual time, so SysTick ticks count instructions: 168 ticks = 1000 instructions on
 * the STM32F405, 25 ticks = 1000 on the MPS2 (a resolution of 40 instructions).
 * Nothing here is QEMU-specific beyond that: on a real STM32F4 the same registers do the
 * same things (docs/firmware.md, "Porting the PIL build to a board").
 */
#ifndef PMSM_PIL_BOARD_H
#define PMSM_PIL_BOARD_H

#include <stddef.h>
#include <stdint.h>

/* the SysTick input clock of the modelled board (QEMU netduinoplus2: SYSCLK 168 MHz;
   mps2-an500: 25 MHz) and, on the STM32F405, USART1's interrupt number */
#ifdef PIL_BOARD_MPS2_AN500
#ifndef PIL_SYSTICK_HZ
#define PIL_SYSTICK_HZ 25000000u
#endif
#else
#ifndef PIL_SYSTICK_HZ
#define PIL_SYSTICK_HZ 168000000u
#endif
#define BOARD_USART1_IRQ 37u
#endif

void board_init(void);
/* board_cortexm.c: SysTick free-running at the core clock, its wrap interrupt on */
void board_systick_start(void);
/* bytes received and not yet taken; copies at most `max` into `out` */
size_t board_uart_take(uint8_t *out, size_t max);
/* sleep (WFI) until a byte or a timer tick arrives */
void board_wait(void);
void board_uart_write(const uint8_t *data, size_t n);
/* semihosting link: host seconds of silence so far (virtual time does not pass while a
   read waits); 0 on the USART link, whose idle timer runs on SysTick */
unsigned board_link_silent_s(void);
/* SysTick ticks since board_init (64 bits: never wraps in practice) */
uint64_t board_ticks(void);
uint32_t board_rx_overruns(void);
/* semihosting: write a NUL-terminated line to QEMU's console, end QEMU with a status */
void board_console(const char *text);
void board_exit(int status) __attribute__((noreturn));

#endif /* PMSM_PIL_BOARD_H */
