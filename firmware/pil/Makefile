# Processor-in-the-loop (PIL) build of the reference firmware: src/ bare metal on a
# Cortex-M4F (STM32F405, QEMU machine netduinoplus2), docs/firmware.md.
#
#   make -C firmware/pil            build/pil/pmsm_pil_{float,fixed}.elf (USART1 link) and
#                                   pmsm_pil_{float,fixed}_semihosting.elf (the bench link
#                                   through semihosting host-file I/O, -DPIL_LINK_SEMIHOSTING)
#   make -C firmware/pil run-fixed LINK=/dev/pts/N   QEMU on a pty (the bench's side)
#
# Variables: CROSS (default arm-none-eabi-), BUILD (default ../build/pil), QEMU,
# EXTRA_CFLAGS. The float build keeps IEEE binary64 (software double on the M4F's
# single-precision FPU, libgcc) with -ffp-contract=off and no -ffast-math, so it rounds
# as the host build does; the fixed build is Q24 integer code.

CROSS ?= arm-none-eabi-
CC = $(CROSS)gcc
SIZE = $(CROSS)size
QEMU ?= qemu-system-arm
BUILD ?= ../build/pil
CPU = -mcpu=cortex-m4 -mthumb -mfloat-abi=hard -mfpu=fpv4-sp-d16
CFLAGS_ALL = -std=c99 -O2 -ffp-contract=off -fno-fast-math -Wall -Wextra -Werror \
	-ffunction-sections -fdata-sections $(CPU) -I../src -I. $(EXTRA_CFLAGS)
LDFLAGS_ALL = $(CPU) -nostartfiles -T pil.ld -Wl,--gc-sections --specs=nano.specs \
	--specs=nosys.specs
SRC = ../src/controller.c ../src/protocol.c ../src/sin_table.c
PIL = main.c board_stm32f4.c startup.c
HDR = $(wildcard ../src/*.h) board.h
QEMU_ARGS = -machine netduinoplus2 -nodefaults -display none -icount shift=0 \
	-semihosting-config enable=on,target=native

.PHONY: all run-float run-fixed clean

all: $(BUILD)/pmsm_pil_float.elf $(BUILD)/pmsm_pil_fixed.elf \
	$(BUILD)/pmsm_pil_float_semihosting.elf $(BUILD)/pmsm_pil_fixed_semihosting.elf

$(BUILD)/pmsm_pil_float.elf: $(SRC) $(PIL) $(HDR) pil.ld Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_ALL) $(LDFLAGS_ALL) -o $@ $(SRC) $(PIL) -lm
	$(SIZE) $@

$(BUILD)/pmsm_pil_float_semihosting.elf: $(SRC) $(PIL) $(HDR) pil.ld Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_ALL) -DPIL_LINK_SEMIHOSTING $(LDFLAGS_ALL) -o $@ $(SRC) $(PIL) -lm

$(BUILD)/pmsm_pil_fixed_semihosting.elf: $(SRC) $(PIL) $(HDR) pil.ld Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_ALL) -DPMSM_FIXED -DPIL_LINK_SEMIHOSTING $(LDFLAGS_ALL) -o $@ $(SRC) $(PIL)

$(BUILD)/pmsm_pil_fixed.elf: $(SRC) $(PIL) $(HDR) pil.ld Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_ALL) -DPMSM_FIXED $(LDFLAGS_ALL) -o $@ $(SRC) $(PIL)
	$(SIZE) $@

run-float run-fixed: run-%: $(BUILD)/pmsm_pil_%.elf
	$(QEMU) $(QEMU_ARGS) -serial $(LINK) -kernel $<

clean:
	rm -f $(BUILD)/pmsm_pil_*.elf
