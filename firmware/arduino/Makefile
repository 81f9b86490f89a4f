# Offline build of the eccbridge sketch with Debian's Arduino core (no arduino-cli, no network).
#
#   make -C firmware/arduino                   Uno  -> build/uno/eccbridge.{elf,hex}
#   make -C firmware/arduino BOARD=mega        Mega -> build/mega/eccbridge.{elf,hex}
#   make -C firmware/arduino BAUD=1000000      1 Mbaud instead of 115200
#   make -C firmware/arduino upload PORT=/dev/ttyACM0     flash with avrdude
#   make -C firmware/arduino ECCB_FLAGS='-DECCB_ENCODER_CPR=1200'    any option of config.h
#   make -C firmware/arduino BUILD_DIR=/tmp/x  build elsewhere (the tests do)
#   make -C firmware/arduino paths             print where the ELF and HEX go
#
# It follows the recipes of the core's platform.txt (the flags arduino-cli uses: -Os, -flto,
# gnu++11, sections + --gc-sections), so sizes match an arduino-cli build. Our sources compile
# with -Wall -Wextra -Werror; the Arduino core with its own flags and warnings off (-w, the
# Arduino default), because its warnings are not ours to fix. The core also gets
# -DDECIMAL_DIG=__DECIMAL_DIG__: Debian's gcc 5.4 hides DECIMAL_DIG from C++11 and WString.cpp
# needs it (this workaround exists only here, never in the sketch). Hand-written rather than
# arduino-mk's Arduino.mk because that applies one set of flags to core and sketch alike, and
# -Werror could not be limited to our files.
# The build fails when flash or static RAM exceed BUDGET_PCT (55) percent of the board's (50 until
# issue 16 and 17 raised it for the sync output and the settings in EEPROM; docs/firmware.md).

BOARD ?= uno
ARDUINO_DIR ?= /usr/share/arduino
BUILD_DIR ?= build/$(BOARD)
BUDGET_PCT ?= 55
PORT ?= /dev/ttyACM0
BAUD ?=
ECCB_FLAGS ?=

SKETCH := eccbridge
SKETCH_DIR ?= $(SKETCH)
AVR_DIR := $(ARDUINO_DIR)/hardware/arduino/avr
CORE_DIR := $(AVR_DIR)/cores/arduino

ifeq ($(BOARD),uno)
  MCU := atmega328p
  VARIANT := standard
  BOARD_DEF := ARDUINO_AVR_UNO
  FLASH_MAX := 32256
  RAM_MAX := 2048
  AVRDUDE_PROG := arduino
else ifeq ($(BOARD),mega)
  MCU := atmega2560
  VARIANT := mega
  BOARD_DEF := ARDUINO_AVR_MEGA2560
  FLASH_MAX := 253952
  RAM_MAX := 8192
  AVRDUDE_PROG := wiring
else
  $(error BOARD must be uno or mega, not '$(BOARD)')
endif
UPLOAD_SPEED := 115200

CC := avr-gcc
CXX := avr-g++
AR := avr-gcc-ar
OBJCOPY := avr-objcopy
SIZE := avr-size
AVRDUDE := avrdude

DEFS := -mmcu=$(MCU) -DF_CPU=16000000L -DARDUINO=10807 -D$(BOARD_DEF) -DARDUINO_ARCH_AVR
ifneq ($(BAUD),)
  DEFS += -DECCB_BAUD=$(BAUD)UL
endif
INCLUDES := -I$(CORE_DIR) -I$(AVR_DIR)/variants/$(VARIANT)

COMMON := -g -Os -ffunction-sections -fdata-sections -MMD -flto
CORE_CFLAGS := -c $(COMMON) -w -std=gnu11 -fno-fat-lto-objects
CORE_CXXFLAGS := -c $(COMMON) -w -std=gnu++11 -fpermissive -fno-exceptions \
  -fno-threadsafe-statics -Wno-error=narrowing -DDECIMAL_DIG=__DECIMAL_DIG__
CORE_SFLAGS := -c -g -x assembler-with-cpp -flto -MMD
SKETCH_CXXFLAGS := -c $(COMMON) -std=gnu++11 -fno-exceptions -fno-threadsafe-statics \
  -Wall -Wextra -Werror $(ECCB_FLAGS)
LDFLAGS := -Os -g -flto -fuse-linker-plugin -Wl,--gc-sections -mmcu=$(MCU) -Wall -Wextra -Werror

CORE_SRC_C := $(wildcard $(CORE_DIR)/*.c)
CORE_SRC_CXX := $(wildcard $(CORE_DIR)/*.cpp)
CORE_SRC_S := $(wildcard $(CORE_DIR)/*.S)
CORE_OBJS := $(patsubst $(CORE_DIR)/%,$(BUILD_DIR)/core/%.o,$(CORE_SRC_C) $(CORE_SRC_CXX) $(CORE_SRC_S))
SKETCH_SRC := $(wildcard $(SKETCH_DIR)/*.cpp)
SKETCH_OBJS := $(BUILD_DIR)/sketch/$(SKETCH).ino.o \
  $(patsubst $(SKETCH_DIR)/%,$(BUILD_DIR)/sketch/%.o,$(SKETCH_SRC))

ELF := $(BUILD_DIR)/$(SKETCH).elf
HEX := $(BUILD_DIR)/$(SKETCH).hex
# Flags that change the objects: a change rebuilds everything.
STAMP := $(BUILD_DIR)/flags.stamp
FLAGS_ID := $(MCU) $(BAUD) $(ECCB_FLAGS)

.PHONY: all size upload clean check-tools paths FORCE
all: $(HEX) size

check-tools:
	@command -v $(CXX) >/dev/null || { echo "avr-g++ not found: apt-get install gcc-avr avr-libc" >&2; exit 1; }
	@test -f $(CORE_DIR)/Arduino.h || { echo "Arduino core not found in $(CORE_DIR): apt-get install arduino-core-avr" >&2; exit 1; }

$(STAMP): FORCE | check-tools
	@mkdir -p $(@D)
	@echo '$(FLAGS_ID)' | cmp -s - $@ || echo '$(FLAGS_ID)' > $@

$(BUILD_DIR)/core/%.c.o: $(CORE_DIR)/%.c $(STAMP)
	@mkdir -p $(@D)
	@$(CC) $(CORE_CFLAGS) $(DEFS) $(INCLUDES) $< -o $@
$(BUILD_DIR)/core/%.cpp.o: $(CORE_DIR)/%.cpp $(STAMP)
	@mkdir -p $(@D)
	@$(CXX) $(CORE_CXXFLAGS) $(DEFS) $(INCLUDES) $< -o $@
$(BUILD_DIR)/core/%.S.o: $(CORE_DIR)/%.S $(STAMP)
	@mkdir -p $(@D)
	@$(CC) $(CORE_SFLAGS) $(DEFS) $(INCLUDES) $< -o $@
$(BUILD_DIR)/core.a: $(CORE_OBJS)
	@rm -f $@
	@$(AR) rcs $@ $^

# The .ino as arduino-cli sees it: C++ with Arduino.h included first.
$(BUILD_DIR)/sketch/$(SKETCH).ino.o: $(SKETCH_DIR)/$(SKETCH).ino $(STAMP)
	@mkdir -p $(@D)
	@echo "  CXX  $<"
	@$(CXX) $(SKETCH_CXXFLAGS) $(DEFS) $(INCLUDES) -I$(SKETCH_DIR) -x c++ -include Arduino.h $< -o $@
$(BUILD_DIR)/sketch/%.cpp.o: $(SKETCH_DIR)/%.cpp $(STAMP)
	@mkdir -p $(@D)
	@echo "  CXX  $<"
	@$(CXX) $(SKETCH_CXXFLAGS) $(DEFS) $(INCLUDES) -I$(SKETCH_DIR) $< -o $@

$(ELF): $(SKETCH_OBJS) $(BUILD_DIR)/core.a
	@echo "  LD   $@"
	@$(CC) $(LDFLAGS) -o $@ $(SKETCH_OBJS) $(BUILD_DIR)/core.a -L$(BUILD_DIR) -lm
$(HEX): $(ELF)
	@$(OBJCOPY) -O ihex -R .eeprom $< $@

# Flash = .text + .data, static RAM = .data + .bss + .noinit (arduino-cli's size regexes).
size: $(ELF)
	@$(SIZE) -A $(ELF) | awk -v board=$(BOARD) -v fmax=$(FLASH_MAX) -v rmax=$(RAM_MAX) \
	  -v pct=$(BUDGET_PCT) -v elf=$(ELF) ' \
	  $$1 == ".text" || $$1 == ".data" { flash += $$2 } \
	  $$1 == ".data" || $$1 == ".bss" || $$1 == ".noinit" { ram += $$2 } \
	  END { \
	    printf "eccbridge %s: flash %d of %d bytes (%.1f%%), static RAM %d of %d bytes (%.1f%%); budget %d%%\n", \
	      board, flash, fmax, 100 * flash / fmax, ram, rmax, 100 * ram / rmax, pct; \
	    printf "eccbridge %s: %s\n", board, elf; \
	    if (flash * 100 > fmax * pct || ram * 100 > rmax * pct) { \
	      print "eccbridge: over the " pct "% budget" > "/dev/stderr"; exit 1 } }'

upload: $(HEX) size
	$(AVRDUDE) -p $(MCU) -c $(AVRDUDE_PROG) -P $(PORT) -b $(UPLOAD_SPEED) -D -U flash:w:$(HEX):i

clean:
	rm -rf $(BUILD_DIR)

paths:
	@echo "elf $(abspath $(ELF))"
	@echo "hex $(abspath $(HEX))"

FORCE:

-include $(wildcard $(BUILD_DIR)/core/*.d $(BUILD_DIR)/sketch/*.d)
