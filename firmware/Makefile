# accel_selfcal firmware (see README.md).
#   make deps       install the Debian toolchains (sdcc, sdcc-ucsim, gcc-arm-none-eabi, valgrind)
#   make host       build/host/libaccel_fw.so (the Python tests load it through ctypes)
#   make s08 m0plus m4f   cross builds with their sizes
#   make sim-test   the shared vectors inside uCsim's HCS08 simulator (cycles per sample)
#   make report     every figure, one JSON line, docs/results/firmware_report.{txt,json}
DEB_PACKAGES := sdcc sdcc-ucsim gcc-arm-none-eabi libnewlib-arm-none-eabi \
                binutils-arm-none-eabi valgrind gcc make

PYTHON ?= $(shell test -x ../.venv/bin/python && echo ../.venv/bin/python || echo python3)
CC     ?= gcc
B      := build
SRC    := src/accel_fw.c
HDR    := include/accel_fw.h
CFLAGS_HOST := -std=c99 -Wall -Wextra -pedantic -Werror -O2 -fPIC -Iinclude

SDCC        := sdcc
SDCC_FLAGS  := -ms08 --std-c99 --opt-code-size -Iinclude
# MC9S08QG8: RAM 0x0060-0x025F (512 B), flash 0xE000-0xFFFF (8 KB)
S08_LAYOUT  := --code-loc 0xE000 --data-loc 0x0060 --xram-loc 0x0100 --xram-size 0x0160 \
               --stack-loc 0x025F
ARM_CC      := arm-none-eabi-gcc
ARM_FLAGS   := -std=c99 -Os -ffunction-sections -fdata-sections -Wall -Wextra -Iinclude \
               -nostartfiles -specs=nano.specs -specs=nosys.specs -Wl,--gc-sections -fstack-usage

.PHONY: deps host s08 m0plus m4f cross sim-test callgrind report clean

deps:
	apt-get update
	DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $(DEB_PACKAGES)

host: $(B)/host/libaccel_fw.so $(B)/host/fw_bench

$(B)/host/libaccel_fw.so: $(SRC) $(HDR) host/fw_host.c
	mkdir -p $(B)/host
	$(CC) $(CFLAGS_HOST) -shared $(SRC) host/fw_host.c -o $@

$(B)/host/fw_bench: $(SRC) $(HDR) host/fw_bench.c
	mkdir -p $(B)/host
	$(CC) $(CFLAGS_HOST) -g $(SRC) host/fw_bench.c -o $@

clean:
	rm -rf $(B)
