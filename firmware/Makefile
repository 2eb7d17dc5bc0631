# accel_selfcal firmware (see README.md).
#   make deps       install the Debian toolchains (sdcc, sdcc-ucsim, gcc-arm-none-eabi, valgrind)
#   make host       build/host/libaccel_fw.so (the Python tests load it through ctypes)
#   make s08 m0plus m4f   cross builds with their sizes
#   make sim-test   the shared vectors inside uCsim's HCS08 simulator (cycles per sample)
#   make s08full sim-full-test   the host's settings (the build that agrees with the
#                   Python core within one count) on the same HCS08 core, sized for a
#                   16 KB / 1 KB part: what the QG8 lacks the memory for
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
# The S08 image refines the median's coarse bin with 16 values (FW_FINE_SHIFT=4) to fit its
# 512 B of RAM; the host and Cortex-M builds use 32 (the default, 5). See README.md.
S08_SHIFT   := 4
# ... and keeps the lagged mean length (no cluster model: FW_CLUSTERS=0, its 225 B of RAM
# are not there). The host and Cortex-M builds have FW_CLUSTERS=8 (the default).
S08_DEFS    := -DFW_FINE_SHIFT=$(S08_SHIFT) -DFW_CLUSTERS=0
SDCC_FLAGS  := -ms08 --std-c99 --opt-code-size -Iinclude $(S08_DEFS)
# MC9S08QG8: RAM 0x0060-0x025F (512 B), flash 0xE000-0xFFFF (8 KB). SDCC's direct-page
# registers at 0x0060 (6 B), everything else (XSEG, reached by extended addressing) from
# 0x0066 up, the stack from 0x025F down; tools/report.py checks that they do not meet.
S08_LAYOUT  := --code-loc 0xE000 --data-loc 0x0060 --xram-loc 0x0066 --xram-size 0x01FA \
               --stack-loc 0x025F
ARM_CC      := arm-none-eabi-gcc

.PHONY: deps host s08 s08full m0plus m4f sim sim-full cross sim-test sim-full-test callgrind \
        report clean

deps:
	apt-get update
	DEBIAN_FRONTEND=noninteractive apt-get install -y --no-install-recommends $(DEB_PACKAGES)

# libaccel_fw.so: the default (32-value fine bin); libaccel_fw_s08.so and fw_bench_s08: the
# S08 image's settings, so the simulator's output can be checked against the host.
HOST_OUT := $(B)/host/libaccel_fw.so $(B)/host/libaccel_fw_s08.so $(B)/host/fw_bench \
            $(B)/host/fw_bench_s08
host: $(HOST_OUT)

$(B)/host/libaccel_fw.so: $(SRC) $(HDR) host/fw_host.c
	mkdir -p $(B)/host
	$(CC) $(CFLAGS_HOST) -shared $(SRC) host/fw_host.c -o $@

$(B)/host/libaccel_fw_s08.so: $(SRC) $(HDR) host/fw_host.c
	mkdir -p $(B)/host
	$(CC) $(CFLAGS_HOST) $(S08_DEFS) -shared $(SRC) host/fw_host.c -o $@

$(B)/host/fw_bench: $(SRC) $(HDR) host/fw_bench.c targets/fw_io.h
	mkdir -p $(B)/host
	$(CC) $(CFLAGS_HOST) -g $(SRC) host/fw_bench.c -o $@

$(B)/host/fw_bench_s08: $(SRC) $(HDR) host/fw_bench.c targets/fw_io.h
	mkdir -p $(B)/host
	$(CC) $(CFLAGS_HOST) $(S08_DEFS) -g $(SRC) host/fw_bench.c -o $@

# -- MC9S08QG8 (SDCC) ----------------------------------------------------------------
SDCC_S08 := $(SDCC) $(SDCC_FLAGS) --stack-auto --out-fmt-ihx
s08: $(B)/s08/s08.ihx
$(B)/s08/s08.ihx: $(SRC) $(HDR) targets/s08_main.c
	mkdir -p $(B)/s08
	$(SDCC_S08) -DFW_CONST_CONFIG -c $(SRC) -o $(B)/s08/accel_fw.rel
	$(SDCC_S08) -DFW_CONST_CONFIG $(S08_LAYOUT) targets/s08_main.c $(B)/s08/accel_fw.rel -o $@

# The simulator image: the same core, compiled the same way, with the harness; its stack
# sits apart (0x7F00 down, painted 0x7C00-0x7EF0) so the deepest stack can be read back.
SIM_LAYOUT := --code-loc 0x8000 --data-loc 0x0060 --xram-loc 0x0066 --xram-size 0x1000 \
              --stack-loc 0x7EFF
SIM_PAINT  := --paint-lo 0x7C00 --paint-hi 0x7EF0 --stack-top 0x7F00
sim: $(B)/sim/sim.ihx
$(B)/sim/sim.ihx: $(SRC) $(HDR) targets/sim_main.c targets/fw_io.h
	mkdir -p $(B)/sim
	$(SDCC_S08) -c $(SRC) -o $(B)/sim/accel_fw.rel
	$(SDCC_S08) -Itargets -DPAINT_LO=0x7C00 -DPAINT_HI=0x7EF0 $(SIM_LAYOUT) \
	    targets/sim_main.c $(B)/sim/accel_fw.rel -o $@

# samples per vector in the simulator (6 vectors; about 0.5 s per 1000 samples here)
SIM_SAMPLES ?= 6000
sim-test: sim host
	$(PYTHON) tools/sim_run.py --max-samples $(SIM_SAMPLES) $(SIM_PAINT) --json $(B)/sim/sim_results.json

# -- the host's settings on the HCS08 (FW_FINE_SHIFT=5, FW_CLUSTERS=8) ---------------------
# The build whose output agrees with the Python core within one count on every vector needs
# about 11.7 KB of flash and 908 B of RAM on this core: it is sized for an HCS08 with 16 KB
# of flash (0xC000-0xFFFF) and 1 KB of RAM (0x0060-0x045F), and run in the simulator
# like the QG8's image, against the default host runner.
SDCC_FULL   := $(SDCC) -ms08 --std-c99 --opt-code-size -Iinclude --stack-auto --out-fmt-ihx
FULL_LAYOUT := --code-loc 0xC000 --data-loc 0x0060 --xram-loc 0x0066 --xram-size 0x03FA \
               --stack-loc 0x045F
s08full: $(B)/s08full/s08.ihx
$(B)/s08full/s08.ihx: $(SRC) $(HDR) targets/s08_main.c
	mkdir -p $(B)/s08full
	$(SDCC_FULL) -DFW_CONST_CONFIG -c $(SRC) -o $(B)/s08full/accel_fw.rel
	$(SDCC_FULL) -DFW_CONST_CONFIG $(FULL_LAYOUT) targets/s08_main.c $(B)/s08full/accel_fw.rel -o $@

sim-full: $(B)/simfull/sim.ihx
$(B)/simfull/sim.ihx: $(SRC) $(HDR) targets/sim_main.c targets/fw_io.h
	mkdir -p $(B)/simfull
	$(SDCC_FULL) -c $(SRC) -o $(B)/simfull/accel_fw.rel
	$(SDCC_FULL) -Itargets -DPAINT_LO=0x7C00 -DPAINT_HI=0x7EF0 $(SIM_LAYOUT) \
	    targets/sim_main.c $(B)/simfull/accel_fw.rel -o $@

SIM_FULL_SAMPLES ?= $(SIM_SAMPLES)
sim-full-test: sim-full host
	$(PYTHON) tools/sim_run.py --max-samples $(SIM_FULL_SAMPLES) $(SIM_PAINT) \
	    --image $(B)/simfull/sim.ihx --host-bench $(B)/host/fw_bench \
	    --json $(B)/simfull/sim_results.json

# -- Cortex-M0+ and Cortex-M4F (gcc-arm-none-eabi) -------------------------------------
ARM_COMMON := -mthumb -std=c99 -Os -ffunction-sections -fdata-sections -Wall -Wextra -Werror \
              -Iinclude -DFW_CONST_CONFIG -fstack-usage -fcallgraph-info=su -nostartfiles \
              --specs=nano.specs -Wl,--gc-sections -T targets/cortexm.ld
M0PLUS_FLAGS := -mcpu=cortex-m0plus -Wl,--defsym=FLASH_SIZE=0x8000 -Wl,--defsym=RAM_SIZE=0x1000
M4F_FLAGS    := -mcpu=cortex-m4 -mfloat-abi=hard -mfpu=fpv4-sp-d16 \
                -Wl,--defsym=FLASH_SIZE=0x40000 -Wl,--defsym=RAM_SIZE=0x10000
m0plus: $(B)/m0plus/fw.elf
m4f: $(B)/m4f/fw.elf
$(B)/%/fw.elf: $(SRC) $(HDR) targets/arm_main.c targets/cortexm.ld
	mkdir -p $(B)/$*
	$(ARM_CC) $(if $(filter m0plus,$*),$(M0PLUS_FLAGS),$(M4F_FLAGS)) $(ARM_COMMON) \
	    -dumpdir $(B)/$*/ -Wl,-Map=$(B)/$*/fw.map $(SRC) targets/arm_main.c -o $@
	arm-none-eabi-size -A $@ > $(B)/$*/size.txt
	$(PYTHON) tools/stack_depth.py Reset_Handler $(B)/$*/*.ci > $(B)/$*/stack.txt

cross: s08 m0plus m4f

# -- host instructions per sample (valgrind callgrind on fw_bench) ------------------------
callgrind: host
	$(PYTHON) tools/report.py --callgrind-only

report: host s08 s08full m0plus m4f sim-test sim-full-test
	$(PYTHON) tools/report.py --sim-json $(B)/sim/sim_results.json \
	    --sim-full-json $(B)/simfull/sim_results.json

clean:
	rm -rf $(B)
