# Processor-in-the-loop (PIL) build of the reference firmware: src/ bare metal on a
# Cortex-M4F (STM32F405, QEMU machine netduinoplus2) or a Cortex-M7 with a
# double-precision FPU (MPS2 AN500, QEMU machine mps2-an500), docs/firmware.md.
#
#   make -C firmware/pil            build/pil/pmsm_pil_{float,fixed}.elf (USART1 link),
#                                   pmsm_pil_{float,fixed}_semihosting.elf (the bench link
#                                   through semihosting host-file I/O, -DPIL_LINK_SEMIHOSTING)
#                                   and pmsm_pil_{float,fixed}_mps2_an500.elf (the M7 board,
#                                   semihosting link, builds m7-f64 / m7-q24)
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
CPU_M7 = -mcpu=cortex-m7 -mthumb -mfloat-abi=hard -mfpu=fpv5-d16
WARN_OPT = -std=c99 -O2 -ffp-contract=off -fno-fast-math -Wall -Wextra -Werror \
	-ffunction-sections -fdata-sections -I../src -I. $(EXTRA_CFLAGS)
CFLAGS_ALL = $(WARN_OPT) $(CPU)
LD_COMMON = -nostartfiles -L. -Wl,--gc-sections --specs=nano.specs --specs=nosys.specs
LDFLAGS_ALL = $(CPU) -T pil.ld $(LD_COMMON)
M7_FLAGS = $(WARN_OPT) $(CPU_M7) -DPIL_BOARD_MPS2_AN500 -DPIL_LINK_SEMIHOSTING \
	-T pil_mps2_an500.ld $(LD_COMMON)
SRC = ../src/controller.c ../src/protocol.c ../src/sin_table.c
PIL = main.c board_cortexm.c board_stm32f4.c startup.c
PIL_M7 = main.c board_cortexm.c board_mps2_an500.c startup.c
HDR = $(wildcard ../src/*.h) board.h pil_sections.ld
QEMU_ARGS = -machine netduinoplus2 -nodefaults -display none -icount shift=0 \
	-semihosting-config enable=on,target=native

.PHONY: all run-float run-fixed clean

all: $(BUILD)/pmsm_pil_float.elf $(BUILD)/pmsm_pil_fixed.elf \
	$(BUILD)/pmsm_pil_float_semihosting.elf $(BUILD)/pmsm_pil_fixed_semihosting.elf \
	$(BUILD)/pmsm_pil_float_mps2_an500.elf $(BUILD)/pmsm_pil_fixed_mps2_an500.elf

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

$(BUILD)/pmsm_pil_float_mps2_an500.elf: $(SRC) $(PIL_M7) $(HDR) pil_mps2_an500.ld Makefile
	@mkdir -p $(BUILD)
	$(CC) $(M7_FLAGS) '-DPFW_BUILD_ID="m7-f64"' -o $@ $(SRC) $(PIL_M7) -lm
	$(SIZE) $@

$(BUILD)/pmsm_pil_fixed_mps2_an500.elf: $(SRC) $(PIL_M7) $(HDR) pil_mps2_an500.ld Makefile
	@mkdir -p $(BUILD)
	$(CC) $(M7_FLAGS) -DPMSM_FIXED '-DPFW_BUILD_ID="m7-q24"' -o $@ $(SRC) $(PIL_M7)
	$(SIZE) $@

run-float run-fixed: run-%: $(BUILD)/pmsm_pil_%.elf
	$(QEMU) $(QEMU_ARGS) -serial $(LINK) -kernel $<

clean:
	rm -f $(BUILD)/pmsm_pil_*.elf
