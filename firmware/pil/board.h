/*
 * board.h - the processor-in-the-loop (PIL) platform layer: the reference firmware
 * bare metal on an STM32F405 (Cortex-M4F), as QEMU's `netduinoplus2` machine models it.
 *
 *   USART1 (0x40011000)  the bench link: RX by interrupt into a ring buffer, TX polled;
 *                        or, built with -DPIL_LINK_SEMIHOSTING, the same bytes through
 *                        semihosting host-file I/O on the bench's pty (SYS_READ of a
 *                        whole period per call: QEMU's USART model takes one byte per
 *                        main-loop turn, 20-25 us each; docs/firmware.md)
 *   SysTick              free-running tick counter at the core clock (168 MHz), extended
 *                        to 64 bits by its wrap interrupt: the loop-time clock and the
 *                        idle timer
 *   semihosting          exit status and one line of counters at the end (QEMU
 *                        -semihosting-config enable=on,target=native)
 *
 * Under `qemu-system-arm -icount shift=0` one guest instruction is one nanosecond of
 * virtual time, so SysTick ticks count instructions: 168 ticks = 1000 instructions.
 * Nothing here is QEMU-specific beyond that: on a real STM32F4 the same registers do the
 * same things (docs/firmware.md, "Porting the PIL build to a board").
 */
#ifndef PMSM_PIL_BOARD_H
#define PMSM_PIL_BOARD_H

#include <stddef.h>
#include <stdint.h>

/* the SysTick input clock of the modelled board (QEMU netduinoplus2: SYSCLK 168 MHz) */
#ifndef PIL_SYSTICK_HZ
#define PIL_SYSTICK_HZ 168000000u
#endif

void board_init(void);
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
