# Motor-board firmware (Arduino Mega 2560, ATmega2560 at 16 MHz).
#
#   make                       build/omni_base.elf and build/omni_base.hex (avr-gcc, -Os)
#   make size                  avr-size of the ELF (flash = text + data, RAM = data + bss)
#   make flash PORT=/dev/ttyACM0   write the hex through the Arduino bootloader (avrdude)
#   make arduino-sketch        build/omni_base_fw/: the same sources as one flat Arduino IDE sketch
#   make unit-cycles           compile each unit alone (-c) and fail on a circle between units
#   make host-test             build the portable modules and their unit tests with the host gcc
#                              and run them on the shared vectors (test/vectors/*.json)
#   make DEFINES="-DGEAR_RATIO_MILLI=19200 -DMOTOR_INVERT_MASK=0x2"   compile-time configuration
#                              (include/config.h lists every option)

MCU      ?= atmega2560
F_CPU    ?= 16000000UL
PORT     ?= /dev/ttyACM0
BAUD     ?= 115200
DEFINES  ?=

AVR_CC      ?= avr-gcc
AVR_OBJCOPY ?= avr-objcopy
AVR_NM      ?= avr-nm
AVR_SIZE    ?= avr-size
AVRDUDE     ?= avrdude
HOST_CC     ?= gcc
PYTHON      ?= python3

BUILD    ?= build
PORTABLE := src/crc16.c src/frame.c src/messages.c src/quadrature.c src/velocity_loop.c \
            src/lsm6dso.c src/board_imu.c \
            src/board.c src/board_control.c src/boot_id.c
AVR_SRC  := $(PORTABLE) src/avr/main.c src/avr/clock.c src/avr/uart.c \
            src/avr/encoders.c src/avr/motors.c src/avr/estop.c src/avr/supply.c src/avr/boot.c src/avr/diag.c \
            src/avr/spi.c
HEADERS  := $(wildcard include/*.h src/avr/*.h)

WARN      := -Wall -Wextra -Werror -Wshadow -Wstrict-prototypes -Wundef
AVR_FLAGS := -mmcu=$(MCU) -DF_CPU=$(F_CPU) -Os -std=gnu99 $(WARN) -Iinclude -Isrc/avr \
             -ffunction-sections -fdata-sections -fshort-enums $(DEFINES)
AVR_LDFLAGS := -mmcu=$(MCU) -Wl,--gc-sections

ELF := $(BUILD)/omni_base.elf
HEX := $(BUILD)/omni_base.hex

.PHONY: all size flash host-test arduino-sketch unit-cycles clean
all: $(HEX)

$(ELF): $(AVR_SRC) $(HEADERS) Makefile
	@mkdir -p $(BUILD)
	$(AVR_CC) $(AVR_FLAGS) $(AVR_SRC) $(AVR_LDFLAGS) -o $@

$(HEX): $(ELF)
	$(AVR_OBJCOPY) -O ihex -R .eeprom $< $@

size: $(ELF)
	$(AVR_SIZE) --format=berkeley $<
	@$(AVR_SIZE) --format=avr --mcu=$(MCU) $< 2>/dev/null || true

flash: $(HEX)
	$(AVRDUDE) -c wiring -p m2560 -P $(PORT) -b $(BAUD) -D -U flash:w:$(HEX):i

# --- no circles between translation units -----------------------------------------------------
# The portable modules sit above nothing AVR; in src/avr, state shared by several units lives in a
# unit of its own (diag.c), and the idle test on the event bits several units set is inline in
# hal.h (clock_idle).
OBJ_DIR := $(BUILD)/obj
AVR_OBJ := $(patsubst src/%.c,$(OBJ_DIR)/%.o,$(AVR_SRC))
$(OBJ_DIR)/%.o: src/%.c $(HEADERS) Makefile
	@mkdir -p $(dir $@)
	$(AVR_CC) $(AVR_FLAGS) -c $< -o $@

unit-cycles: $(AVR_OBJ)
	$(PYTHON) tools/unit_cycles.py --nm $(AVR_NM) $(AVR_OBJ)

# --- Arduino IDE -------------------------------------------------------------------------------
# The IDE compiles every .c file of a sketch folder and links the Arduino core as an archive; our
# main() and ISRs then keep the core's main(), millis() and Serial out of the link. The .ino is
# only there because the IDE wants one (named like its folder).
SKETCH := $(BUILD)/omni_base_fw
arduino-sketch: $(AVR_SRC) $(HEADERS)
	@rm -rf $(SKETCH) && mkdir -p $(SKETCH)
	cp $(AVR_SRC) $(HEADERS) $(SKETCH)/
	printf '%s\n' '// omni_base motor board: the firmware is plain C (main() in main.c).' \
	  '// Board: Arduino Mega or Mega 2560; Upload as usual. Options: config.h.' \
	  > $(SKETCH)/omni_base_fw.ino
	@echo "sketch in $(SKETCH): open omni_base_fw.ino in the Arduino IDE"

# --- host unit tests ---------------------------------------------------------------------------
# The sanitizers when this gcc has them and their binaries run here (some containers forbid it).
SANITIZE ?= $(shell t=$$(mktemp) && echo 'int main(void){return 0;}' | \
              $(HOST_CC) -x c -fsanitize=address,undefined -o $$t - 2>/dev/null && \
              ASAN_OPTIONS=detect_leaks=0 $$t && echo -fsanitize=address,undefined \
              -fno-sanitize-recover=all -fno-omit-frame-pointer; rm -f $$t)
HOST_FLAGS := -std=c99 -O1 -g -Wall -Wextra -Werror -Wshadow -Wconversion -pedantic \
              -Iinclude -Itest -I$(BUILD)/host $(SANITIZE) $(DEFINES)
VECTORS  := ../test/vectors/protocol_v1.json ../test/vectors/velocity_loop.json
TEST_SRC := $(wildcard test/test_*.c) test/check.c
HOST_BIN := $(BUILD)/host/run_tests

$(BUILD)/host/vectors.h: tools/gen_c_vectors.py $(VECTORS)
	@mkdir -p $(BUILD)/host
	$(PYTHON) tools/gen_c_vectors.py $(VECTORS) -o $@

$(HOST_BIN): $(PORTABLE) $(TEST_SRC) $(HEADERS) test/check.h $(BUILD)/host/vectors.h Makefile
	$(HOST_CC) $(HOST_FLAGS) $(PORTABLE) $(TEST_SRC) -lm -o $@

host-test: $(HOST_BIN)
	$(HOST_BIN)

clean:
	rm -rf $(BUILD)
