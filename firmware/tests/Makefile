# Host-built unit tests of the firmware's plain-C++ logic (no Arduino, no AVR):
#   make -C firmware/tests          build and run
# The pytest wrapper tests/test_firmware_logic.py does the same into a temporary directory.
SKETCH := ../arduino/eccbridge
BUILD_DIR ?= build
CXX ?= g++
CXXFLAGS ?= -std=c++11 -O1 -g -Wall -Wextra -Werror -Wshadow
LOGIC := control.cpp profile.cpp motion.cpp report.cpp device.cpp commands.cpp sync.cpp \
  settings.cpp protocol.cpp protocol_messages.cpp
TESTS := $(wildcard test_*.cpp) support.cpp

$(BUILD_DIR)/host_tests: $(addprefix $(SKETCH)/,$(LOGIC)) $(TESTS) $(wildcard *.h $(SKETCH)/*.h)
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS) -I$(SKETCH) -I. -o $@ $(addprefix $(SKETCH)/,$(LOGIC)) $(TESTS) -lm

.PHONY: run clean
run: $(BUILD_DIR)/host_tests
	$(BUILD_DIR)/host_tests
.DEFAULT_GOAL := run

clean:
	rm -rf $(BUILD_DIR)
