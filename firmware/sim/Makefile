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

HARNESS_SOURCES = omni_base_sim.c sim_run.c sim_commands.c sim_reset.c sim_profile.c sim_wheels.c \
                  sim_plant.c sim_link.c sim_inputs.c sim_imu.c
HARNESS_HEADERS = sim_harness.h sim_run.h sim_commands.h sim_reset.h sim_profile.h sim_wheels.h \
                  sim_plant.h sim_link.h sim_inputs.h sim_imu.h

$(BUILD)/omni_base_sim: $(HARNESS_SOURCES) $(HARNESS_HEADERS) | $(BUILD)
	$(CC) $(CFLAGS) $(SIMAVR_CFLAGS) -o $@ $(HARNESS_SOURCES) $(SIMAVR_LIBS) -lutil -lm

$(BUILD)/test_board.elf: test_board.c | $(BUILD)
	$(AVR_CC) $(AVR_CFLAGS) -o $@ $<

$(BUILD):
	mkdir -p $@

clean:
	rm -rf $(BUILD)
