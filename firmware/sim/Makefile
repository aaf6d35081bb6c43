# The simavr harness (omni_base_sim) and its own AVR test program. Kept apart from the firmware's
# Makefile: `make -C firmware/sim` builds both into firmware/sim/build/.
#   needs: gcc, libsimavr-dev (simavr 1.6), gcc-avr, avr-libc
BUILD ?= build
CC ?= cc
AVR_CC ?= avr-gcc
SIMAVR_CFLAGS ?= -I/usr/include/simavr
SIMAVR_LIBS ?= -lsimavr
CFLAGS ?= -O2 -g -Wall -Wextra -std=gnu11
AVR_CFLAGS ?= -mmcu=atmega2560 -DF_CPU=16000000UL -Os -Wall -Wextra -std=gnu11

.PHONY: all clean
all: $(BUILD)/omni_base_sim $(BUILD)/test_board.elf

$(BUILD)/omni_base_sim: omni_base_sim.c sim_inputs.c sim_inputs.h sim_imu.c sim_imu.h sim_link.c \
  sim_link.h | $(BUILD)
	$(CC) $(CFLAGS) $(SIMAVR_CFLAGS) -o $@ omni_base_sim.c sim_inputs.c sim_imu.c sim_link.c \
	  $(SIMAVR_LIBS) \
	  -lutil -lm

$(BUILD)/test_board.elf: test_board.c | $(BUILD)
	$(AVR_CC) $(AVR_CFLAGS) -o $@ $<

$(BUILD):
	mkdir -p $@

clean:
	rm -rf $(BUILD)
