# ddrive - software-in-the-loop rig for a differential-drive robot base.
#
#   make demo    install what is missing, build, bring up vcan0, drive a square, plot it
#   make test    install what is missing, run every test (CMocka, firmware-arm, pytest over vcan0)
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
LDLIBS    := -linih -lm

ifeq ($(V),1)
Q :=
else
Q := @
endif

# ---------------------------------------------------------------- sources
FW_SRC    := $(sort $(wildcard firmware/src/*.c)) $(GEN)/ddrive_can.c $(GEN)/ddrive_params.c
SIM_SRC   := $(filter-out sim/main.c,$(sort $(wildcard sim/*.c))) $(GEN)/default_robot.c
FAKE_SRC  := $(sort $(wildcard tests/unit/fake_*.c))
TEST_SRC  := $(sort $(wildcard tests/unit/test_*.c))
TEST_BIN  := $(patsubst tests/unit/%.c,$(BUILD)/test/bin/%,$(TEST_SRC))

obj = $(patsubst %.c,$(BUILD)/$(1)/%.o,$(2))

# ---------------------------------------------------------------- phony targets
.PHONY: all test unit-test integration-test host-test tools-test clean vcan firmware-arm bench demo run \
        bootstrap fuzz fuzz-smoke soak
all: $(if $(wildcard sim/main.c),$(BUILD)/rel/ddrive-sim) $(BUILD)/rel/canecho

bootstrap:
	$(Q)tools/bootstrap

test: bootstrap
	$(Q)$(MAKE) --no-print-directory unit-test
	$(Q)$(MAKE) --no-print-directory firmware-arm
	$(Q)$(MAKE) --no-print-directory fuzz-smoke
	$(Q)$(MAKE) --no-print-directory host-test
	$(Q)$(MAKE) --no-print-directory tools-test
	$(Q)$(MAKE) --no-print-directory integration-test

unit-test: $(TEST_BIN)
	$(Q)tools/run-unit-tests $(TEST_BIN)

host-test:
	$(Q)if [ -d host/tests ]; then cd host && ../$(PY) -m pytest -q tests; fi

tools-test: all
	$(Q)$(PY) -m pytest -q -p no:cacheprovider tests/tools

integration-test: all
	$(Q)tools/vcan-run --timeout 900 -- $(PY) -m pytest -q -p no:cacheprovider tests/integration

vcan:
	$(Q)tools/vcan-up

run: bootstrap all
	$(Q)tools/vcan-run --timeout 0 -- $(BUILD)/rel/ddrive-sim --truth

demo: bootstrap
	$(Q)if [ -x tools/demo ]; then tools/demo; else echo "make demo arrives with issue 6 (host tool)"; fi

bench: bootstrap all
	$(Q)$(PY) tools/bench/run.py

soak: bootstrap all
	$(Q)$(PY) tools/soak.py --hours $${SOAK_HOURS:-24} $${SOAK_CHAOS:+--chaos}

fuzz: bootstrap $(GEN)/ddrive_can.h
	$(Q)tools/fuzz --seconds $${FUZZ_SECONDS:-120}

fuzz-smoke: $(GEN)/ddrive_can.h
	$(Q)if [ -x tools/fuzz ]; then tools/fuzz --seconds 10; fi

clean:
	rm -rf $(BUILD) out

# ---------------------------------------------------------------- generated codec (from the DBC)
# the frame codec and the parameter table; proto/gen_codec.py says how to add a parameter
$(GEN)/ddrive_can.c $(GEN)/ddrive_can.h $(GEN)/ddrive_params.c $(GEN)/ddrive_params.h &: \
        $(DBC) proto/gen_codec.py host/pyproject.toml
	@mkdir -p $(GEN)
	@echo "  GEN     $(GEN)/ddrive_can.{c,h} $(GEN)/ddrive_params.{c,h}"
	$(Q)$(PY) proto/gen_codec.py $< $(GEN)

# the default robot's constants: robots/default.ini, embedded as a C string (sim/robot.c)
$(GEN)/default_robot.c: robots/default.ini
	@mkdir -p $(GEN)
	@echo "  GEN     $@"
	$(Q){ echo '/* generated from $< by the Makefile: do not edit */'; \
	      echo 'const char robot_default_ini[] ='; \
	      sed -e 's/\\/\\\\/g' -e 's/"/\\"/g' -e 's/^/    "/' -e 's/$$/\\n"/' $<; \
	      echo ';'; } > $@.tmp && mv $@.tmp $@

# golden vectors for tests/unit/test_codec.c, computed by cantools (never committed)
$(GEN)/golden.h: $(DBC) proto/gen_golden.py
	@mkdir -p $(GEN)
	@echo "  GEN     $@"
	$(Q)$(PY) proto/gen_golden.py $< $@
$(BUILD)/test/tests/unit/test_codec.o $(BUILD)/test/tests/unit/test_lockstep.o: $(GEN)/golden.h

# every object may include the generated header
$(call obj,test,$(FW_SRC) $(SIM_SRC) $(FAKE_SRC) $(TEST_SRC) sim/main.c tools/canecho.c): | $(GEN)/ddrive_can.h
$(call obj,rel,$(FW_SRC) $(SIM_SRC) sim/main.c tools/canecho.c): | $(GEN)/ddrive_can.h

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
# the fakes; libfake.a comes before libsim.a so the fake HAL wins over hal_sim.
$(BUILD)/test/bin/test_%: $(BUILD)/test/tests/unit/test_%.o $(BUILD)/test/libfw.a $(BUILD)/test/libfake.a $(BUILD)/test/libsim.a
	@mkdir -p $(@D)
	@echo "  LD      $@"
	$(Q)$(CC) $(SAN) $< $(BUILD)/test/libfw.a $(BUILD)/test/libfake.a $(BUILD)/test/libsim.a -lcmocka $(LDLIBS) -o $@

$(BUILD)/rel/ddrive-sim: $(BUILD)/rel/sim/main.o $(BUILD)/rel/libsim.a $(BUILD)/rel/libfw.a
	@echo "  LD      $@"
	$(Q)$(CC) $^ $(LDLIBS) -o $@

$(BUILD)/rel/canecho: $(BUILD)/rel/tools/canecho.o
	@echo "  LD      $@"
	$(Q)$(CC) $^ -o $@

# ---------------------------------------------------------------- firmware for Cortex-M
ARM_DIR   := firmware/board/cortex-m
ARM_SRC   := $(FW_SRC) $(sort $(wildcard $(ARM_DIR)/*.c))
# -flto: the modules' small accessors inline across files (about 1.6 KiB less on the M0+)
ARM_FLAGS := $(WARN) -Os -flto -mthumb -mfloat-abi=soft -ffreestanding -fno-common \
             -ffunction-sections -fdata-sections -Ifirmware/include -I$(GEN) -MMD -MP
ARM_LD     = -Os -flto -nostartfiles -Wl,--gc-sections -T$(ARM_DIR)/link.ld -Wl,-Map=$(BUILD)/$(1)/ddrive-fw.map

$(BUILD)/arm-m4/%.o: %.c
	@mkdir -p $(@D)
	@echo "  ARMCC   $< (m4)"
	$(Q)$(ARM_CC) -mcpu=cortex-m4 $(ARM_FLAGS) -c $< -o $@
$(BUILD)/arm-m0p/%.o: %.c
	@mkdir -p $(@D)
	@echo "  ARMCC   $< (m0+)"
	$(Q)$(ARM_CC) -mcpu=cortex-m0plus $(ARM_FLAGS) -c $< -o $@
$(call obj,arm-m4,$(ARM_SRC)) $(call obj,arm-m0p,$(ARM_SRC)): | $(GEN)/ddrive_can.h

$(BUILD)/arm-m4/ddrive-fw.elf: $(call obj,arm-m4,$(ARM_SRC)) $(ARM_DIR)/link.ld
	$(Q)$(ARM_CC) -mcpu=cortex-m4 -mthumb -mfloat-abi=soft $(call ARM_LD,arm-m4) $(filter %.o,$^) -lc -lgcc -o $@
$(BUILD)/arm-m0p/ddrive-fw.elf: $(call obj,arm-m0p,$(ARM_SRC)) $(ARM_DIR)/link.ld
	$(Q)$(ARM_CC) -mcpu=cortex-m0plus -mthumb -mfloat-abi=soft $(call ARM_LD,arm-m0p) $(filter %.o,$^) -lc -lgcc -o $@

firmware-arm: bootstrap
	$(Q)if [ -f $(ARM_DIR)/link.ld ]; then \
	    $(MAKE) --no-print-directory $(BUILD)/arm-m4/ddrive-fw.elf $(BUILD)/arm-m0p/ddrive-fw.elf && \
	    tools/check-firmware --budget $(BUILD)/arm-m4/ddrive-fw.elf --budget $(BUILD)/arm-m0p/ddrive-fw.elf; \
	else echo "firmware-arm: the Cortex-M board files arrive with issue 4"; fi

-include $(shell find $(BUILD) -name '*.d' 2>/dev/null)
