# resplat: plain Makefile, pkg-config is the only probe.
#   make            libraries (static, shared), bin/resplat and the tools (config=release)
#   make test       unit tests + CLI tests (what CI runs)
#   make asan       the same tests under AddressSanitizer + UBSan
#   make ubsan      the same tests built with clang under its UBSan (float casts, implicit truncation)
#   make fuzz SECONDS=60   each libFuzzer target of tests/fuzz/ SECONDS seconds (clang)
#   make bench      benchmarks on ../shared/data and generated clouds (writes bench/results.md)
#   make demo       install missing packages (as root), build, run resplat on a generated cloud
#   make install PREFIX=/usr/local   (DESTDIR= too); make uninstall PREFIX=... removes what it put

config ?= release
BUILD  ?= build/$(config)
BIN    ?= bin
Q      := $(if $(V),,@)
PREFIX ?= /usr/local
PKGS   := libzstd libuv
PNG    := libpng

# pkg-config runs on first use, once (make deps and make demo run before the packages exist); a missing
# package stops the build with pkg-config's message naming it.
pkg_missing = $(error $(shell pkg-config --print-errors --exists $(1) 2>&1 | head -n 1); run 'make deps' as root, or install the Debian packages in tools/deps.sh)
pkg_ask = $(if $(shell pkg-config --exists $(1) && echo ok),$(shell pkg-config $(2) $(1)),$(call pkg_missing,$(1)))
pkg_once = $(eval $(1) := $(call pkg_ask,$(2),$(3)))$($(1))
LIB_CFLAGS = $(call pkg_once,LIB_CFLAGS,$(PKGS),--cflags)
LIB_LIBS   = $(call pkg_once,LIB_LIBS,$(PKGS),--libs)
PNG_CFLAGS = $(call pkg_once,PNG_CFLAGS,$(PNG),--cflags)
PNG_LIBS   = $(call pkg_once,PNG_LIBS,$(PNG),--libs)
PKG_CFLAGS = $(LIB_CFLAGS)
PKG_LIBS   = $(LIB_LIBS)

CPPFLAGS += -Iinclude -Isrc -D_POSIX_C_SOURCE=200809L
CFLAGS   += -std=c11 -Wall -Wextra -Wpedantic -Wshadow -Wstrict-prototypes -Wmissing-prototypes \
            -Wvla -Wformat=2 -fvisibility=hidden -MMD -MP
LDLIBS   += -lm -lpthread

ifeq ($(config),release)
  CFLAGS += -O2 -g -DNDEBUG
else ifeq ($(config),debug)
  CFLAGS += -O0 -g
else ifeq ($(config),asan)
  CFLAGS  += -O1 -g -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer
  LDFLAGS += -fsanitize=address,undefined
endif

LIB_SRC   := $(sort $(wildcard src/*.c src/*/*.c))
LIB_OBJ   := $(LIB_SRC:%.c=$(BUILD)/%.o)
LIB       := $(BUILD)/libresplat.a
TOOL_SRC  := $(filter-out tools/resplat-mpi.c,$(sort $(wildcard tools/*.c)))
TOOLS     := $(TOOL_SRC:tools/%.c=$(BIN)/%)
# bin/resplat-mpi only where Open MPI's compiler wrapper is found (tests/cli/mpi.sh skips without it);
# the wrapper runs this build's compiler (OMPI_CC), so the sanitizer configs build it too.
MPICC     ?= mpicc
HAVE_MPI  := $(shell command -v $(MPICC) >/dev/null 2>&1 && echo yes)
ifeq ($(HAVE_MPI),yes)
  TOOLS   += $(BIN)/resplat-mpi
endif
TEST_SRC  := $(sort $(wildcard tests/test_*.c))
TESTS     := $(TEST_SRC:tests/%.c=$(BUILD)/tests/%)
TEST_SUPPORT := $(filter-out $(TEST_SRC),$(sort $(wildcard tests/*.c)))
TEST_SUPPORT_OBJ := $(TEST_SUPPORT:%.c=$(BUILD)/%.o)
# Measuring programs of bench/ (the library's internals, the tests' shapes); `make test` builds them so
# that they follow the API, `make bench` runs them.
BENCH_PROGS := $(BUILD)/bench/seams $(BUILD)/bench/api_stream

.PHONY: all test asan bench demo deps clean install uninstall check-header check-deps
all: $(TOOLS)

# Keep objects and test programs between builds (they are intermediate files of pattern rules).
.SECONDARY:

$(BUILD)/%.o: %.c
	@mkdir -p $(dir $@)
	$(if $(Q),@echo "  CC   $<")
	$(Q)$(CC) $(CPPFLAGS) $(PKG_CFLAGS) $(CFLAGS) -c $< -o $@

# <mpi.h> and libmpi reach resplat-mpi alone, through the wrapper.
$(BUILD)/tools/resplat-mpi.o: tools/resplat-mpi.c
	@mkdir -p $(dir $@)
	$(if $(Q),@echo "  MPICC $<")
	$(Q)OMPI_CC=$(CC) $(MPICC) $(CPPFLAGS) $(PKG_CFLAGS) $(CFLAGS) -c $< -o $@

$(BIN)/resplat-mpi: $(BUILD)/tools/resplat-mpi.o $(LIB)
	@mkdir -p $(BIN)
	$(Q)OMPI_CC=$(CC) $(MPICC) $(LDFLAGS) $^ $(PKG_LIBS) $(LDLIBS) -o $@

# libpng reaches resplat-render alone.
$(BUILD)/tools/resplat-render.o: PKG_CFLAGS += $(PNG_CFLAGS)
$(BIN)/resplat-render: PKG_LIBS += $(PNG_LIBS)

# The mean-shift weight loop (src/core/meanshift.c) has a data-dependent trip count, which -O2's
# very-cheap vectoriser cost model never takes; the elementwise float operations stay the same.
$(BUILD)/src/core/meanshift.o: CFLAGS += -fvect-cost-model=dynamic

$(LIB): $(LIB_OBJ)
	$(Q)rm -f $@ && $(AR) rcs $@ $^

# $(BIN) (bin/) holds the last build's programs (release unless config= says otherwise).
$(BIN)/%: $(BUILD)/tools/%.o $(LIB)
	@mkdir -p $(BIN)
	$(Q)$(CC) $(LDFLAGS) $^ $(PKG_LIBS) $(LDLIBS) -o $@

$(BUILD)/tests/%: $(BUILD)/tests/%.o $(TEST_SUPPORT_OBJ) $(LIB)
	$(Q)$(CC) $(LDFLAGS) $^ $(PKG_LIBS) $(LDLIBS) -o $@

$(BUILD)/bench/%: $(BUILD)/bench/%.o $(TEST_SUPPORT_OBJ) $(LIB)
	$(Q)$(CC) $(LDFLAGS) $^ $(PKG_LIBS) $(LDLIBS) -o $@

# Each public header (the product's resplat.h, the tools' resplat_tools.h) must compile alone as C99.
check-header: $(BUILD)/ansi.ok $(BUILD)/ansi_tools.ok
$(BUILD)/ansi.ok: include/resplat.h
$(BUILD)/ansi_tools.ok: include/resplat_tools.h include/resplat.h
$(BUILD)/ansi.ok $(BUILD)/ansi_tools.ok:
	@mkdir -p $(BUILD)
	$(Q)printf '#include "%s"\nint main(void){return 0;}\n' $(notdir $<) > $(@:.ok=.c)
	$(Q)$(CC) -std=c99 -pedantic -Wall -Wextra -Werror -Iinclude $(@:.ok=.c) -o $(@:.ok=) && touch $@

# The layering of src/ (src/README.md, "Layers"), checked on the includes of every file.
check-deps:
	$(Q)sh tests/check_deps.sh src tools

test: $(TOOLS) $(TESTS) $(BENCH_PROGS) check-header check-deps
	$(Q)BUILD=$(BUILD) BIN=$(BIN) sh tests/run.sh $(TESTS)

asan:
	$(Q)$(MAKE) --no-print-directory config=asan BUILD=build/asan BIN=build/asan/bin test

# ---- fuzzing (libFuzzer) and the clang UBSan build (tests/fuzz/README.md) -------------------------
# The fuzz targets of tests/fuzz/ are linked into test_fuzz (every `make test` replays their corpus with
# this build's compiler); `make fuzz` builds them with clang's libFuzzer into build/fuzz/fuzz/ and runs
# each SECONDS seconds (FUZZ_TARGETS picks some, FUZZ_FLAGS adds libFuzzer options). `make ubsan`: the
# tests under clang's UBSan.
FUZZ_TARGETS ?= ply las text obj zstd options resample
FUZZ_OBJ  := $(patsubst %,$(BUILD)/tests/fuzz/%.o,fuzz_common $(addprefix fuzz_,$(FUZZ_TARGETS)))
FUZZ_BINS := $(FUZZ_TARGETS:%=$(BUILD)/fuzz/%)
SECONDS   ?= 60
CLANG     ?= clang
# implicit-conversion (integer truncation and sign change): C defines them, but here an implicit one
# that changes the value is a bug (a negative count turned into a huge size_t, a cut index), since the
# deliberate narrowings are casts; the library holds a single such check that the optimiser cannot
# prove away (grid.c's `below += v < m`), so it costs nothing. float-cast-overflow is part of clang's
# undefined group and named for the reader: float-to-int of NaN or beyond range.
UBSAN_CHECKS := undefined,float-cast-overflow,implicit-conversion
ifeq ($(config),fuzz)
  CC       := $(CLANG)
  CPPFLAGS += -DRS_LIBFUZZER
  CFLAGS   += -O1 -g -fno-omit-frame-pointer -fsanitize=fuzzer-no-link,address,undefined,float-cast-overflow \
              -fno-sanitize-recover=all
  LDFLAGS  += -fsanitize=fuzzer,address,undefined,float-cast-overflow
  # src/core/ (the resample target's) without comparison tracing: its integer compares are of counts
  # and indices computed from the points, never of input bytes, so the tracing fed libFuzzer's
  # mutator nothing to match, at half the target's time (bench/fuzz.md). In CPPFLAGS since
  # meanshift.o's CFLAGS are set below.
  $(BUILD)/src/core/%.o: CPPFLAGS += -fno-sanitize-coverage=trace-cmp
else ifeq ($(config),ubsan)
  CC       := $(CLANG)
  CFLAGS   += -O1 -g -fno-omit-frame-pointer -fsanitize=$(UBSAN_CHECKS) -fno-sanitize-recover=all
  LDFLAGS  += -fsanitize=$(UBSAN_CHECKS)
  # tests/cli/readme_example.sh links its program with these
  export CC
  export RS_SANITIZE := $(UBSAN_CHECKS)
endif
ifneq ($(filter fuzz ubsan,$(config)),)
  # clang's -Wformat=2 also wants a format attribute on the va_list wrappers (error.c, util.c, the CLI)
  CFLAGS += -Wno-format-nonliteral
  $(BUILD)/src/core/meanshift.o: CFLAGS := $(filter-out -fvect-cost-model=%,$(CFLAGS))   # gcc's option
endif
$(FUZZ_OBJ) $(BUILD)/tests/test_fuzz.o: CPPFLAGS += -Itests
$(BUILD)/tests/test_fuzz: $(BUILD)/tests/test_fuzz.o $(TEST_SUPPORT_OBJ) $(FUZZ_OBJ) $(LIB)
	$(Q)$(CC) $(LDFLAGS) $^ $(PKG_LIBS) $(LDLIBS) -o $@

$(BUILD)/fuzz/%: $(BUILD)/tests/fuzz/fuzz_%.o $(BUILD)/tests/fuzz/fuzz_common.o $(LIB)
	@mkdir -p $(dir $@)
	$(Q)$(CC) $(LDFLAGS) $^ $(PKG_LIBS) $(LDLIBS) -o $@

.PHONY: fuzz fuzz-run ubsan
fuzz:
	$(Q)$(MAKE) --no-print-directory config=fuzz BUILD=build/fuzz fuzz-run
fuzz-run: $(FUZZ_BINS)
	$(Q)RS_FUZZ_FLAGS='$(FUZZ_FLAGS)' sh tests/fuzz/run.sh $(SECONDS) $(BUILD) $(FUZZ_TARGETS)

ubsan:
	$(Q)$(MAKE) --no-print-directory config=ubsan BUILD=build/ubsan BIN=build/ubsan/bin test
# ---- end of the fuzzing block ----------------------------------------------------------------------

bench: $(TOOLS) $(BENCH_PROGS)
	$(Q)BIN=$(BIN) BUILD=$(BUILD) sh bench/run.sh

deps:
	$(Q)sh tools/deps.sh

demo: deps
	$(Q)$(MAKE) --no-print-directory all
	$(Q)BIN=$(BIN) sh tools/demo.sh

# ---- packaging: shared library, pkg-config file, install / uninstall ----------------------------
# libresplat.so.MAJOR.MINOR (soname libresplat.so.MAJOR; the version is RS_VERSION_STRING of
# resplat.h) from the same objects as libresplat.a, which are built -fPIC for it; it records its own
# zstd and libuv dependencies, so `-lresplat` alone links. resplat.pc is made from resplat.pc.in.
VERSION    := $(shell sed -n 's/^\#define RS_VERSION_STRING "\([0-9.]*\)"/\1/p' include/resplat.h)
SOMAJOR    := $(word 1,$(subst ., ,$(VERSION)))
SONAME     := libresplat.so.$(SOMAJOR)
SHLIB_NAME := $(SONAME).$(word 2,$(subst ., ,$(VERSION)))
SHLIB      := $(BUILD)/$(SHLIB_NAME)
PC         := $(BUILD)/resplat.pc
BINDIR     ?= $(PREFIX)/bin
LIBDIR     ?= $(PREFIX)/lib
INCLUDEDIR ?= $(PREFIX)/include
MANDIR     ?= $(PREFIX)/share/man
MAN_PAGES  := man/resplat.1 man/resplat-eval.1 man/resplat-baseline.1
HEADERS    := include/resplat.h include/resplat_tools.h

$(LIB_OBJ): CFLAGS += -fPIC
all: $(SHLIB)

$(SHLIB): $(LIB_OBJ)
	$(Q)$(CC) -shared -Wl,-soname,$(SONAME) $(LDFLAGS) $^ $(LIB_LIBS) $(LDLIBS) -o $@

$(PC): resplat.pc.in include/resplat.h
	@mkdir -p $(dir $@)
	$(Q)sed -e 's|@PREFIX@|$(PREFIX)|' -e 's|@LIBDIR@|$(LIBDIR)|' -e 's|@INCLUDEDIR@|$(INCLUDEDIR)|' \
	        -e 's|@VERSION@|$(VERSION)|' resplat.pc.in > $@

# The .pc names the install paths: remade for each install (a PREFIX may differ from the last one).
.PHONY: $(PC)

install: $(TOOLS) $(LIB) $(SHLIB) $(PC)
	install -d $(DESTDIR)$(BINDIR) $(DESTDIR)$(LIBDIR)/pkgconfig $(DESTDIR)$(INCLUDEDIR) $(DESTDIR)$(MANDIR)/man1
	install -m 755 $(TOOLS) $(DESTDIR)$(BINDIR)/
	install -m 644 $(LIB) $(DESTDIR)$(LIBDIR)/
	install -m 755 $(SHLIB) $(DESTDIR)$(LIBDIR)/
	ln -sf $(SHLIB_NAME) $(DESTDIR)$(LIBDIR)/$(SONAME)
	ln -sf $(SONAME) $(DESTDIR)$(LIBDIR)/libresplat.so
	install -m 644 $(PC) $(DESTDIR)$(LIBDIR)/pkgconfig/
	install -m 644 $(HEADERS) $(DESTDIR)$(INCLUDEDIR)/
	install -m 644 $(MAN_PAGES) $(DESTDIR)$(MANDIR)/man1/

# Removes exactly the files install puts (the directories stay: they may hold other packages' files).
uninstall:
	rm -f $(TOOLS:$(BIN)/%=$(DESTDIR)$(BINDIR)/%)
	rm -f $(DESTDIR)$(LIBDIR)/libresplat.a $(DESTDIR)$(LIBDIR)/$(SHLIB_NAME) $(DESTDIR)$(LIBDIR)/$(SONAME) \
	      $(DESTDIR)$(LIBDIR)/libresplat.so $(DESTDIR)$(LIBDIR)/pkgconfig/resplat.pc
	rm -f $(HEADERS:include/%=$(DESTDIR)$(INCLUDEDIR)/%) $(MAN_PAGES:man/%=$(DESTDIR)$(MANDIR)/man1/%)

clean:
	rm -rf build bin

-include $(LIB_OBJ:.o=.d) $(TOOL_SRC:%.c=$(BUILD)/%.d) $(BUILD)/tools/resplat-mpi.d $(TEST_SRC:%.c=$(BUILD)/%.d) $(TEST_SUPPORT_OBJ:.o=.d) \
         $(BENCH_PROGS:=.d) $(FUZZ_OBJ:.o=.d)
