# Builds tdlab_robot.ino for the Arduino Uno (ATmega328P, 16 MHz) with Debian's packages only:
#   apt-get install -y gcc-avr avr-libc arduino-core-avr
# make            -> build/tdlab_robot.elf, build/tdlab_robot.hex, and the avr-size summary
# make OPTIONS="-DTDLAB_N_RAYS=0"   compile-time options (pins, sensor count, timings: see the sketch)
# make BUILD=/tmp/x                 build elsewhere (the tests build variants in their own folder)
# make flash PORT=/dev/ttyACM0      upload with avrdude (optiboot, 115200 baud)

ARDUINO ?= /usr/share/arduino/hardware/arduino/avr
BUILD ?= build
OPTIONS ?=
MCU = atmega328p
F_CPU = 16000000L
PORT ?= /dev/ttyACM0

CC = avr-gcc
CXX = avr-g++
OBJCOPY = avr-objcopy
SIZE = avr-size

CORE = $(ARDUINO)/cores/arduino
VARIANT = $(ARDUINO)/variants/standard
WIRE = $(ARDUINO)/libraries/Wire/src
# gcc-avr 5.4's <float.h> lacks DECIMAL_DIG, which Debian's core (Print.cpp) uses.
DEFINES = -mmcu=$(MCU) -DF_CPU=$(F_CPU) -DARDUINO=10807 -DARDUINO_AVR_UNO -DARDUINO_ARCH_AVR \
          -DDECIMAL_DIG=__DECIMAL_DIG__ $(OPTIONS)
INCLUDES = -I$(CORE) -I$(VARIANT) -I$(WIRE) -I$(WIRE)/utility -Iavr -Itdlab_robot
COMMON = $(DEFINES) $(INCLUDES) -Os -g -ffunction-sections -fdata-sections -MMD
CFLAGS = $(COMMON) -std=gnu11
CXXFLAGS = $(COMMON) -std=gnu++11 -fno-exceptions -fno-threadsafe-statics -fpermissive -Wno-error=narrowing
ASFLAGS = $(DEFINES) $(INCLUDES) -x assembler-with-cpp
LDFLAGS = -mmcu=$(MCU) -Os -Wl,--gc-sections

CORE_C = $(wildcard $(CORE)/*.c)
CORE_CXX = $(wildcard $(CORE)/*.cpp)
CORE_S = $(wildcard $(CORE)/*.S)
CORE_OBJS = $(patsubst $(CORE)/%,$(BUILD)/core/%.o,$(CORE_C) $(CORE_CXX) $(CORE_S))
LIB_OBJS = $(BUILD)/lib/Wire.cpp.o $(BUILD)/lib/twi.c.o $(BUILD)/lib/Servo.cpp.o
SKETCH_OBJ = $(BUILD)/sketch/tdlab_robot.cpp.o

.PHONY: all size clean flash
all: $(BUILD)/tdlab_robot.hex size

$(BUILD)/core/%.c.o: $(CORE)/%.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/core/%.cpp.o: $(CORE)/%.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@
$(BUILD)/core/%.S.o: $(CORE)/%.S
	@mkdir -p $(dir $@)
	$(CC) $(ASFLAGS) -c $< -o $@
$(BUILD)/lib/Wire.cpp.o: $(WIRE)/Wire.cpp
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -c $< -o $@
$(BUILD)/lib/twi.c.o: $(WIRE)/utility/twi.c
	@mkdir -p $(dir $@)
	$(CC) $(CFLAGS) -c $< -o $@
$(BUILD)/lib/Servo.cpp.o: avr/Servo.cpp avr/Servo.h
	@mkdir -p $(dir $@)
	$(CXX) $(CXXFLAGS) -Wall -Wextra -c $< -o $@

# The sketch is compiled as the IDE would: Arduino.h first, then the .ino as C++.
$(BUILD)/sketch/tdlab_robot.cpp: tdlab_robot/tdlab_robot.ino
	@mkdir -p $(dir $@)
	printf '#include <Arduino.h>\n#line 1 "%s"\n' "$(abspath $<)" > $@
	cat $< >> $@
$(SKETCH_OBJ): $(BUILD)/sketch/tdlab_robot.cpp tdlab_robot/tdlab_robot_core.h tdlab_robot/tdlab_frame.h
	$(CXX) $(CXXFLAGS) -Wall -Wextra -c $< -o $@

$(BUILD)/core.a: $(CORE_OBJS)
	rm -f $@
	avr-ar rcs $@ $^

$(BUILD)/tdlab_robot.elf: $(SKETCH_OBJ) $(LIB_OBJS) $(BUILD)/core.a
	$(CC) $(LDFLAGS) $(SKETCH_OBJ) $(LIB_OBJS) $(BUILD)/core.a -lm -o $@

$(BUILD)/tdlab_robot.hex: $(BUILD)/tdlab_robot.elf
	$(OBJCOPY) -O ihex -R .eeprom $< $@

size: $(BUILD)/tdlab_robot.elf
	$(SIZE) $<
	@$(SIZE) -C --mcu=$(MCU) $< 2>/dev/null | grep -E 'Program|Data' || true

flash: $(BUILD)/tdlab_robot.hex
	avrdude -p $(MCU) -c arduino -P $(PORT) -b 115200 -D -U flash:w:$<:i

clean:
	rm -rf $(BUILD)

-include $(wildcard $(BUILD)/*/*.d)
