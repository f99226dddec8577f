# ddrive - software-in-the-loop rig for a differential-drive robot base.
#
#   make demo    install what is missing, build, bring up vcan0, drive a square, plot it
#   make test    install what is missing, run every test (CMocka, firmware-arm, pytest over
#                socketcand natively and over vcan0)
#
# Quiet unless V=1. Header dependencies through -MMD.

# ---------------------------------------------------------------- settings
CC        ?= cc
ARM_CC    ?= arm-none-eabi-gcc
BUILD     ?= build
VENV      ?= .venv
PY        := $(VENV)/bin/python
GEN       := $(BUILD)/gen
DBC       ?= proto/ddrive.dbc

WARN      := -std=c99 -Wall -Wextra -Wconversion -Wshadow -Wdouble-promotion \
             -Wstrict-prototypes -Werror
SAN       := -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
CPPFLAGS  := -Ifirmware/include -I$(GEN) -Isim -MMD -MP
HOSTDEFS  := -D_DEFAULT_SOURCE -D_POSIX_C_SOURCE=200809L
TEST_CFLAGS := $(WARN) -Wno-conversion -O1 -g $(SAN) $(HOSTDEFS)
REL_CFLAGS  := $(WARN) -O2 -g $(HOSTDEFS)
LDLIBS    := -linih -lzstd -lm

ifeq ($(V),1)
Q :=
else
Q := @
endif

# ---------------------------------------------------------------- sources
FW_SRC    := $(sort $(wildcard firmware/src/*.c)) $(GEN)/ddrive_can.c $(GEN)/ddrive_params.c \
             $(GEN)/ddrive_rules.c
SIM_SRC   := $(filter-out sim/main.c,$(sort $(wildcard sim/*.c))) $(GEN)/default_robot.c \
             $(GEN)/ddrive_json.c
# tests/unit/firmware/ tests a firmware module, tests/unit/sim/ a simulator module; both
# link the fake HAL in tests/unit/. A test_*.c straight in tests/unit/ (a branch that has not
# moved it yet) builds too. Two tests of one name would share a binary: that stops make.
FAKE_SRC  := $(sort $(wildcard tests/unit/fake_*.c))
TEST_SRC  := $(sort $(wildcard tests/unit/test_*.c tests/unit/firmware/test_*.c tests/unit/sim/test_*.c))
TEST_BIN  := $(addprefix $(BUILD)/test/bin/,$(basename $(notdir $(TEST_SRC))))
$(if $(filter-out $(words $(TEST_BIN)),$(words $(sort $(TEST_BIN)))),\
  $(error two unit tests share a name: $(TEST_SRC)))

obj = $(patsubst %.c,$(BUILD)/$(1)/%.o,$(2))

# A fresh clone has no venv yet: every recipe that runs $(PY) starts with this line, so a
# plain `make` there says what to run instead of failing with a bare "Error 127".
need_py = @test -x $(PY) || { echo "make: $(PY) is missing: run tools/bootstrap first (it installs cantools, python-can, pytest)" >&2; exit 1; }

# ---------------------------------------------------------------- phony targets
.PHONY: all test unit-test replay-test socketcand-test campaign-test pil-test integration-test host-test tools-test \
        clean vcan firmware-arm firmware-pil bench demo run bootstrap fuzz fuzz-smoke soak \
        sequence-test sequence-fuzz
all: $(BUILD)/rel/ddrive-sim $(BUILD)/rel/canecho

bootstrap:
	$(Q)tools/bootstrap

test: bootstrap
	$(Q)$(MAKE) --no-print-directory unit-test
	$(Q)$(MAKE) --no-print-directory firmware-arm
	$(Q)$(MAKE) --no-print-directory fuzz-smoke
	$(Q)$(MAKE) --no-print-directory sequence-test
	$(Q)$(MAKE) --no-print-directory host-test
	$(Q)$(MAKE) --no-print-directory tools-test
	$(Q)$(MAKE) --no-print-directory replay-test
	$(Q)$(MAKE) --no-print-directory socketcand-test
	$(Q)$(MAKE) --no-print-directory campaign-test
	$(Q)$(MAKE) --no-print-directory pil-test
	$(Q)$(MAKE) --no-print-directory integration-test

unit-test: $(TEST_BIN)
	$(Q)tests/run-unit-tests $(TEST_BIN)

host-test: all
	$(need_py)
	$(Q)cd host && ../$(PY) -m pytest -q tests

tools-test: all
	$(need_py)
	$(Q)$(PY) -m pytest -q -p no:cacheprovider tests/tools

# system tests that need no bus (deterministic replays), natively
replay-test: all
	$(need_py)
	$(Q)$(PY) -m pytest -q -p no:cacheprovider tests/replay

# system tests over socketcand (ddrive-sim --socketcand: TCP on loopback), natively: no vcan, no guest
socketcand-test: all
	$(need_py)
	$(Q)$(PY) -m pytest -q -p no:cacheprovider tests/socketcand

# campaigns (docs/campaigns.md): quick.toml on local processes, a LocalCluster and real
# dask scheduler/worker processes on 127.0.0.1; resume, killed workers, bad specs
campaign-test: all
	$(need_py)
	$(Q)$(PY) -m pytest -q -p no:cacheprovider tests/campaign
# processor in the loop (docs/pil.md): the corpus byte-identical on the PIL images, and
# their fault reports; DDRIVE_PIL_ELFS (space-separated) chooses the images, default both.
# Then the integration suite's bus-free replays of the watchdog, a flood and the time wrap
# against the M0 image (DDRIVE_PIL_ELF, the suite's --pil switch), natively.
PIL_SUBSET := cmd_timeout or flood_replayed or time_wrap
pil-test: all firmware-pil
	$(need_py)
	$(Q)$(PY) -m pytest -q -p no:cacheprovider tests/pil
	$(Q)DDRIVE_PIL_ELF=$(BUILD)/pil-m0/ddrive-fw.elf $(PY) -m pytest -q -p no:cacheprovider \
	    tests/integration/test_reliability.py -k '$(PIL_SUBSET)'

# About 22 minutes alone on the 2-core development machine; the guest's limit leaves room for a
# loaded one. A test stuck for 10 minutes gets its stack dumped, and the limit's SIGTERM still
# ends in pytest's summary of what failed (tests/integration/conftest.py).
integration-test: all
	$(need_py)
	$(Q)tools/vcan-run --timeout 3600 -- $(PY) -m pytest -q -rfE -o faulthandler_timeout=600 \
	    -p no:cacheprovider --durations=10 tests/integration

vcan:
	$(Q)tools/vcan-up

run: bootstrap all
	$(Q)tools/vcan-run --timeout 0 -- $(BUILD)/rel/ddrive-sim --truth

demo: bootstrap
	$(Q)tools/demo

bench: bootstrap all firmware-pil
	$(Q)$(PY) tools/bench/run.py

soak: bootstrap all
	$(Q)$(PY) tools/soak.py --hours $${SOAK_HOURS:-24} $${SOAK_CHAOS:+--chaos}

fuzz: bootstrap $(GEN)/ddrive_can.h
	$(Q)tools/fuzz --seconds $${FUZZ_SECONDS:-120}
	$(Q)$(MAKE) --no-print-directory sequence-fuzz

fuzz-smoke: $(GEN)/ddrive_can.h
	$(Q)tools/fuzz --seconds 10

clean:
	rm -rf $(BUILD) out

# ---------------------------------------------------------------- sequence tests (tests/sequence)
# The firmware on the simulator's HAL and plant as one shared library for ctypes. The fixed
# budget (seeded, derandomized, about a minute of CPU) is part of `make test`; the cases of the
# defects of issue 22 not yet fixed xfail (strict) unless SEQ_STRICT=1. The long run, in `make
# fuzz`, draws new sequences for SEQ_FUZZ_EXAMPLES examples (random seed, printed).
SEQ_SIM_SRC := $(SIM_SRC)
SEQ_OBJ   := $(patsubst %.c,$(BUILD)/seq/%.o,$(FW_SRC) $(SEQ_SIM_SRC) tests/sequence/seqsim.c)
$(BUILD)/seq/%.o: %.c | $(GEN)/ddrive_can.h
	@mkdir -p $(@D)
	@echo "  CC      $< (seq)"
	$(Q)$(CC) $(CPPFLAGS) $(WARN) -Wno-conversion -O2 -g -fPIC $(HOSTDEFS) -c $< -o $@
$(BUILD)/seq/libseqsim.so: $(SEQ_OBJ)
	@echo "  LD      $@"
	$(Q)$(CC) -shared -Wl,--no-undefined $^ $(LDLIBS) -o $@

sequence-test: $(BUILD)/seq/libseqsim.so
	$(need_py)
	$(Q)SEQ_LIB=$(abspath $(BUILD)/seq/libseqsim.so) SEQ_STRICT=$(SEQ_STRICT) $(PY) -m pytest -q -p no:cacheprovider tests/sequence

sequence-fuzz: $(BUILD)/seq/libseqsim.so
	$(need_py)
	$(Q)SEQ_LIB=$(abspath $(BUILD)/seq/libseqsim.so) SEQ_STRICT=$(SEQ_STRICT) SEQ_FUZZ_EXAMPLES=$${SEQ_FUZZ_EXAMPLES:-2000} $(PY) -m pytest -q \
	    -p no:cacheprovider tests/sequence -k fuzz

# ---------------------------------------------------------------- generated codec (from the DBC)
# the frame codec, its saturating packers and the parameter table; proto/gen_codec.py says how
# to add a parameter. ddrive_json.{c,h}: the DBC as the simulator's MCAP writer's table, with
# the JSON schemas of host/src/ddrive/mcap_log.py
$(GEN)/ddrive_can.c $(GEN)/ddrive_can.h $(GEN)/ddrive_can_sat.h $(GEN)/ddrive_params.c \
        $(GEN)/ddrive_params.h $(GEN)/ddrive_rules.c $(GEN)/ddrive_rules.h \
        $(GEN)/ddrive_json.c $(GEN)/ddrive_json.h &: \
        $(DBC) proto/gen_codec.py host/pyproject.toml host/src/ddrive/mcap_log.py host/src/ddrive/dbc.py
	$(need_py)
	@mkdir -p $(GEN)
	@echo "  GEN     $(GEN)/ddrive_can.{c,h} $(GEN)/ddrive_can_sat.h $(GEN)/ddrive_params.{c,h} $(GEN)/ddrive_rules.{c,h} $(GEN)/ddrive_json.{c,h}"
	$(Q)$(PY) proto/gen_codec.py $< $(GEN)

# the default robot's constants: robots/default.ini, embedded as a C string (sim/robot.c)
$(GEN)/default_robot.c: robots/default.ini
	@mkdir -p $(GEN)
	@echo "  GEN     $@"
	$(Q){ echo '/* generated from $< by the Makefile: do not edit */'; \
	      echo 'const char robot_default_ini[] ='; \
	      sed -e 's/\\/\\\\/g' -e 's/"/\\"/g' -e 's/^/    "/' -e 's/$$/\\n"/' $<; \
	      echo ';'; } > $@.tmp && mv $@.tmp $@

# golden vectors for tests/unit/firmware/test_codec.c and tests/unit/sim/test_lockstep.c, computed by cantools (never committed)
$(GEN)/golden.h: $(DBC) proto/gen_golden.py
	$(need_py)
	@mkdir -p $(GEN)
	@echo "  GEN     $@"
	$(Q)$(PY) proto/gen_golden.py $< $@
$(call obj,test,$(filter %/test_codec.c %/test_lockstep.c,$(TEST_SRC))): $(GEN)/golden.h

# every object may include the generated header
$(call obj,test,$(FW_SRC) $(SIM_SRC) $(FAKE_SRC) $(TEST_SRC) sim/main.c tests/support/canecho.c): | $(GEN)/ddrive_can.h
$(call obj,rel,$(FW_SRC) $(SIM_SRC) sim/main.c tests/support/canecho.c): | $(GEN)/ddrive_can.h

# ---------------------------------------------------------------- host builds
$(BUILD)/test/%.o: %.c
	@mkdir -p $(@D)
	@echo "  CC      $<"
	$(Q)$(CC) $(CPPFLAGS) $(TEST_CFLAGS) -c $< -o $@

$(BUILD)/rel/%.o: %.c
	@mkdir -p $(@D)
	@echo "  CC      $<"
	$(Q)$(CC) $(CPPFLAGS) $(REL_CFLAGS) -c $< -o $@

# the archives, once per variant (test: sanitized; rel: -O2)
define archives
$(BUILD)/$(1)/libfw.a: $(call obj,$(1),$(FW_SRC))
	$$(Q)rm -f $$@ && ar rcs $$@ $$^
$(BUILD)/$(1)/libsim.a: $(call obj,$(1),$(SIM_SRC)) $(BUILD)/$(1)/empty.o
	$$(Q)rm -f $$@ && ar rcs $$@ $$^
$(BUILD)/$(1)/libfake.a: $(call obj,$(1),$(FAKE_SRC)) $(BUILD)/$(1)/empty.o
	$$(Q)rm -f $$@ && ar rcs $$@ $$^
$(BUILD)/$(1)/empty.o:
	@mkdir -p $$(@D)
	$$(Q)echo 'typedef int ddrive_empty_t;' | $$(CC) -x c -c - -o $$@
endef
$(eval $(call archives,test))
$(eval $(call archives,rel))

# A unit test links its module (pulled from the archives by what it calls) and
# the fakes; libfake.a comes before libsim.a so the fake HAL wins over hal_sim,
# and libfw.a again after libsim.a for the firmware a sim module calls.
define unit_test
$(BUILD)/test/bin/$(basename $(notdir $(1))): $(call obj,test,$(1)) $(BUILD)/test/libfw.a $(BUILD)/test/libfake.a $(BUILD)/test/libsim.a
	@mkdir -p $$(@D)
	@echo "  LD      $$@"
	$$(Q)$$(CC) $$(SAN) $$< $(BUILD)/test/libfw.a $(BUILD)/test/libfake.a $(BUILD)/test/libsim.a $(BUILD)/test/libfw.a -lcmocka $$(LDLIBS) -o $$@
endef
$(foreach t,$(TEST_SRC),$(eval $(call unit_test,$(t))))
# the tests include the fake HAL's header from tests/unit/
$(call obj,test,$(TEST_SRC)): CPPFLAGS += -Itests/unit

$(BUILD)/rel/ddrive-sim: $(BUILD)/rel/sim/main.o $(BUILD)/rel/libsim.a $(BUILD)/rel/libfw.a
	@echo "  LD      $@"
	$(Q)$(CC) $^ $(LDLIBS) -o $@

$(BUILD)/rel/canecho: $(BUILD)/rel/tests/support/canecho.o
	@echo "  LD      $@"
	$(Q)$(CC) $^ -o $@

# ---------------------------------------------------------------- firmware for Cortex-M
ARM_DIR   := firmware/board/cortex-m
# assembly: div64.S, the 64-bit divisions in place of libgcc's (about 0.9 KiB less on the M0+)
ARM_ASM   := $(sort $(wildcard $(ARM_DIR)/*.S))
# -flto: the modules' small accessors inline across files (about 1.6 KiB less on the M0+);
# -fno-inline-functions-called-once: a big handler called once stays a call (about 0.2 KiB
# less on the M0+, whose 16 KiB the product fills)
ARM_FLAGS := $(WARN) -Os -flto -fno-inline-functions-called-once -mthumb -mfloat-abi=soft -ffreestanding -fno-common \
             -ffunction-sections -fdata-sections -Ifirmware/include -I$(GEN) -MMD -MP
ARM_LD     = -Os -flto -nostartfiles -Wl,--gc-sections -T$(2)/link.ld -Wl,-Map=$(BUILD)/$(1)/ddrive-fw.map
# an image's sources: the firmware and its board's C files (board $(1), default ARM_DIR)
arm_src    = $(FW_SRC) $(sort $(wildcard $(or $(1),$(ARM_DIR))/*.c))

# The images: one per part (arm_image NAME,CPU,FLAGS[,BOARD_DIR]: that board's C files and
# link.ld; every board links $(ARM_DIR)/div64.S). The 16 KiB parts (the size budget of
# docs/targets.md, enforced) build the product without the two application features that need more flash (goto and
# calibration: FW_WITH_* of firmware/src/fw_internal.h); arm-m4-full is everything, for a 32 KiB part
# (size reported, float helpers checked). docs/firmware.md says which is which.
ARM_BASE  := -DFW_WITH_GOTO=0 -DFW_WITH_CALIB=0
define arm_image
$(BUILD)/$(1)/%.o: %.c
	@mkdir -p $$(@D)
	@echo "  ARMCC   $$< ($(1))"
	$$(Q)$$(ARM_CC) -mcpu=$(2) $$(ARM_FLAGS) $(3) -c $$< -o $$@
$(BUILD)/$(1)/%.o: %.S
	@mkdir -p $$(@D)
	@echo "  ARMAS   $$< ($(1))"
	$$(Q)$$(ARM_CC) -mcpu=$(2) -mthumb -c $$< -o $$@
$(call obj,$(1),$(call arm_src,$(4))): | $(GEN)/ddrive_can.h
$(BUILD)/$(1)/ddrive-fw.elf: $(call obj,$(1),$(call arm_src,$(4))) $(patsubst %.S,$(BUILD)/$(1)/%.o,$(ARM_ASM)) $(or $(4),$(ARM_DIR))/link.ld
	$$(Q)$$(ARM_CC) -mcpu=$(2) -mthumb -mfloat-abi=soft $$(call ARM_LD,$(1),$(or $(4),$(ARM_DIR))) $$(filter %.o,$$^) -lc -lgcc -o $$@
endef
$(eval $(call arm_image,arm-m4,cortex-m4,$(ARM_BASE)))
$(eval $(call arm_image,arm-m0p,cortex-m0plus,$(ARM_BASE)))
$(eval $(call arm_image,arm-m4-full,cortex-m4,))

firmware-arm: bootstrap
	$(Q)$(MAKE) --no-print-directory $(BUILD)/arm-m4/ddrive-fw.elf $(BUILD)/arm-m0p/ddrive-fw.elf \
	    $(BUILD)/arm-m4-full/ddrive-fw.elf
	$(Q)tools/check-firmware --budget $(BUILD)/arm-m4/ddrive-fw.elf --budget $(BUILD)/arm-m0p/ddrive-fw.elf \
	    $(BUILD)/arm-m4-full/ddrive-fw.elf

# ---------------------------------------------------------------- PIL images (docs/pil.md)
# The full firmware (goto and calibration in) on the PIL board, whose HAL is the
# semihosting channel to ddrive-sim --pil: pil-m0 for QEMU's microbit (Cortex-M0,
# compiled for the M0+ as the product is: the same ARMv6-M code), pil-m4 for mps2-an386.
PIL_DIR   := firmware/board/pil
$(eval $(call arm_image,pil-m0,cortex-m0plus,,$(PIL_DIR)))
$(eval $(call arm_image,pil-m4,cortex-m4,,$(PIL_DIR)))
PIL_ELFS  := $(BUILD)/pil-m0/ddrive-fw.elf $(BUILD)/pil-m4/ddrive-fw.elf

firmware-pil: bootstrap
	$(Q)$(MAKE) --no-print-directory $(PIL_ELFS)
	$(Q)tools/check-firmware $(PIL_ELFS)

-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)
