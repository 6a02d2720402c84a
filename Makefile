# resplat: plain Makefile, pkg-config is the only probe.
#   make            library, bin/resplat and the tools (config=release)
#   make test       unit tests + CLI tests (what CI runs)
#   make asan       the same tests under AddressSanitizer + UBSan
#   make bench      benchmarks on ../shared/data and generated clouds (writes bench/results.md)
#   make demo       install missing packages (as root), build, run resplat on a generated cloud
#   make install PREFIX=/usr/local

config ?= release
BUILD  ?= build/$(config)
BIN    ?= bin
Q      := $(if $(V),,@)
PREFIX ?= /usr/local
PKGS   := libzstd libuv libpng

CPPFLAGS += -Iinclude -Isrc -D_POSIX_C_SOURCE=200809L $(shell pkg-config --cflags $(PKGS) 2>/dev/null)
CFLAGS   += -std=c11 -Wall -Wextra -Wpedantic -Wshadow -Wstrict-prototypes -Wmissing-prototypes \
            -Wvla -Wformat=2 -fvisibility=hidden -MMD -MP
LDLIBS   += $(shell pkg-config --libs $(PKGS) 2>/dev/null) -lm -lpthread

ifeq ($(config),release)
  CFLAGS += -O2 -g -DNDEBUG
else ifeq ($(config),debug)
  CFLAGS += -O0 -g
else ifeq ($(config),asan)
  CFLAGS  += -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
  LDFLAGS += -fsanitize=address,undefined
endif

LIB_SRC   := $(sort $(wildcard src/*.c))
LIB_OBJ   := $(LIB_SRC:%.c=$(BUILD)/%.o)
LIB       := $(BUILD)/libresplat.a
TOOL_SRC  := $(sort $(wildcard tools/*.c))
TOOLS     := $(TOOL_SRC:tools/%.c=$(BIN)/%)
TEST_SRC  := $(sort $(wildcard tests/test_*.c))
TESTS     := $(TEST_SRC:tests/%.c=$(BUILD)/tests/%)
TEST_SUPPORT := $(filter-out $(TEST_SRC),$(sort $(wildcard tests/*.c)))
TEST_SUPPORT_OBJ := $(TEST_SUPPORT:%.c=$(BUILD)/%.o)

.PHONY: all test asan bench demo deps clean install check-header
all: $(TOOLS)

$(BUILD)/%.o: %.c
	@mkdir -p $(dir $@)
	$(if $(Q),@echo "  CC   $<")
	$(Q)$(CC) $(CPPFLAGS) $(CFLAGS) -c $< -o $@

# The mean-shift weight loop (src/meanshift.c) has a data-dependent trip count, which -O2's
# very-cheap vectoriser cost model never takes; the elementwise float operations stay the same.
$(BUILD)/src/meanshift.o: CFLAGS += -fvect-cost-model=dynamic

$(LIB): $(LIB_OBJ)
	$(Q)rm -f $@ && $(AR) rcs $@ $^

# $(BIN) (bin/) holds the last build's programs (release unless config= says otherwise).
$(BIN)/%: $(BUILD)/tools/%.o $(LIB)
	@mkdir -p $(BIN)
	$(Q)$(CC) $(LDFLAGS) $^ $(LDLIBS) -o $@

$(BUILD)/tests/%: $(BUILD)/tests/%.o $(TEST_SUPPORT_OBJ) $(LIB)
	$(Q)$(CC) $(LDFLAGS) $^ $(LDLIBS) -o $@

# The public header must compile alone as C99.
check-header: $(BUILD)/ansi.ok
$(BUILD)/ansi.ok: include/resplat.h
	@mkdir -p $(BUILD)
	$(Q)printf '#include "resplat.h"\nint main(void){return 0;}\n' > $(BUILD)/ansi.c
	$(Q)$(CC) -std=c99 -pedantic -Wall -Wextra -Werror -Iinclude $(BUILD)/ansi.c -o $(BUILD)/ansi && touch $@

test: $(TOOLS) $(TESTS) check-header
	$(Q)BUILD=$(BUILD) BIN=$(BIN) sh tests/run.sh $(TESTS)

asan:
	$(Q)$(MAKE) --no-print-directory config=asan BUILD=build/asan BIN=build/asan/bin test

bench: $(TOOLS)
	$(Q)BIN=$(BIN) sh bench/run.sh

deps:
	$(Q)sh tools/deps.sh

demo: deps
	$(Q)$(MAKE) --no-print-directory all
	$(Q)BIN=$(BIN) sh tools/demo.sh

install: $(TOOLS) $(LIB)
	install -d $(DESTDIR)$(PREFIX)/bin $(DESTDIR)$(PREFIX)/lib $(DESTDIR)$(PREFIX)/include
	install -m 755 $(TOOLS) $(DESTDIR)$(PREFIX)/bin/
	install -m 644 $(LIB) $(DESTDIR)$(PREFIX)/lib/
	install -m 644 include/resplat.h $(DESTDIR)$(PREFIX)/include/

clean:
	rm -rf build bin

-include $(LIB_OBJ:.o=.d) $(TOOL_SRC:%.c=$(BUILD)/%.d) $(TEST_SRC:%.c=$(BUILD)/%.d) $(TEST_SUPPORT_OBJ:.o=.d)
