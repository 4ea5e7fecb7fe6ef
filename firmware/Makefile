# Host (SIL) build of the reference firmware.
#
#   make                 build/pmsm_fw_float and build/pmsm_fw_fixed
#   make check           also build and run the C unit tests of both builds
#   make float32         build/pmsm_fw_float32 (single precision, not bit-exact)
#   make clean
#
# Variables: CC (default cc), BUILD (output folder, default build), EXTRA_CFLAGS.
# src/ is strict ISO C99 (no GNU extensions, -pedantic); only host/ uses POSIX (the pty,
# the socket, CAN on udp_multicast).

CC ?= cc
BUILD ?= build
CSTD = -std=c99 -pedantic
WARN = -Wall -Wextra -Werror
OPT = -O2 -ffp-contract=off
CFLAGS_ALL = $(CSTD) $(OPT) $(WARN) -Isrc $(EXTRA_CFLAGS)

SRC = src/controller.c src/protocol.c src/sin_table.c
HDR = src/pmsm_types.h src/pmsm_math.h src/controller.h src/protocol.h src/parameters.h \
      host/udp_can.h
HOST = host/main.c host/udp_can.c

FLOAT_DEFS =
FIXED_DEFS = -DPMSM_FIXED
FLOAT32_DEFS = -DPMSM_SINGLE

.PHONY: all check float32 clean

all: $(BUILD)/pmsm_fw_float $(BUILD)/pmsm_fw_fixed

float32: $(BUILD)/pmsm_fw_float32

$(BUILD)/pmsm_fw_float: $(SRC) $(HOST) $(HDR) Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_ALL) $(FLOAT_DEFS) -o $@ $(SRC) $(HOST) -lm

$(BUILD)/pmsm_fw_float32: $(SRC) $(HOST) $(HDR) Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_ALL) $(FLOAT32_DEFS) -o $@ $(SRC) $(HOST) -lm

# no -lm: the fixed-point build must not need the floating-point library per period
# (ctl_configure uses plain double arithmetic once, at start-up)
$(BUILD)/pmsm_fw_fixed: $(SRC) $(HOST) $(HDR) Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_ALL) $(FIXED_DEFS) -o $@ $(SRC) $(HOST)

$(BUILD)/unit_float: $(SRC) tests/unit.c $(HDR) Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_ALL) $(FLOAT_DEFS) -o $@ $(SRC) tests/unit.c -lm

$(BUILD)/unit_fixed: $(SRC) tests/unit.c $(HDR) Makefile
	@mkdir -p $(BUILD)
	$(CC) $(CFLAGS_ALL) $(FIXED_DEFS) -o $@ $(SRC) tests/unit.c -lm

check: all $(BUILD)/unit_float $(BUILD)/unit_fixed
	$(BUILD)/unit_float
	$(BUILD)/unit_fixed

clean:
	rm -rf $(BUILD)
