# ESG: the elliptic surface grid server.
#   make            programs into bin/, libraries into lib/
#   make test       every test, then the whole suite again under ASan + UBSan, then
#                   test-petsc (which installs petsc-dev on first use: ~20 s here)
#   make bench      benchmarks (figures, never pass/fail)
#   make test-petsc the PETSc backend (PETSC=1 build in build/petsc): mpirun -n 1, -n 2, -n 3
#   make demo       the main job: every example and the CAD model wing.brep (esg-occt)
# Objects go to $(BUILD); a sanitizer build uses BUILD=build/asan SAN=1.

CC      ?= cc
BUILD   ?= build/release
OUT     ?= .
SAN     ?= 0
PREFIX  ?= /usr/local

BIN := $(OUT)/bin
LIB := $(OUT)/lib

WARN := -Wall -Wextra -Werror -Wshadow -Wstrict-prototypes -Wmissing-prototypes \
        -Wpointer-arith -Wformat=2 -Wvla -Wno-unused-parameter
OPT  := -O2 -g
ifeq ($(SAN),1)
OPT  := -O1 -g -fno-omit-frame-pointer -fsanitize=address,undefined -fno-sanitize-recover=all
endif

# pkg-config answers are looked up once, on first use (after scripts/deps.sh).
memo = $(eval $1 := $(shell $2))$($1)
PKG_CFLAGS = $(call memo,PKG_CFLAGS,pkg-config --cflags libzmq libcjson cairo check)
ZMQ_LIBS   = $(call memo,ZMQ_LIBS,pkg-config --libs libzmq)
CJSON_LIBS = $(call memo,CJSON_LIBS,pkg-config --libs libcjson)
CAIRO_LIBS = $(call memo,CAIRO_LIBS,pkg-config --libs cairo)
CHECK_LIBS = $(call memo,CHECK_LIBS,pkg-config --libs check)

CPPFLAGS := -Iserver/core -Iserver -Iproto -Iclient -I/usr/include/suitesparse \
            -D_POSIX_C_SOURCE=200809L -D_DEFAULT_SOURCE
# -fPIC: the same objects make the static and the shared libraries.
CFLAGS_ALL = -std=c11 $(OPT) $(WARN) -fPIC -pthread -MMD -MP $(PKG_CFLAGS) $(HYPRE_CPPFLAGS) \
             $(PETSC_CPPFLAGS) $(CFLAGS)
# OpenBLAS is named before UMFPACK so that its BLAS symbols bind first.
LA_LIBS := -Wl,--no-as-needed -lopenblas -Wl,--as-needed -lumfpack -lamd -lsuitesparseconfig
# Debian's libcgns-dev ships no pkg-config file.
CGNS_LIBS := -lcgns
# What each library needs from the system, beyond the libraries below it.
CORE_NEEDS  = $(CGNS_LIBS) -lz $(PETSC_LIBS) $(HYPRE_LIBS) $(LA_LIBS) -lm -pthread
PROTO_NEEDS = $(ZMQ_LIBS) $(CJSON_LIBS)
PLOT_NEEDS  = $(CAIRO_LIBS)

# Krylov-AMG inside Newton (hypre's GMRES + BoomerAMG, esg_linsolve_hypre.c):
# on by default (Debian's libhypre-dev, OpenMPI with it; scripts/deps.sh
# installs them); HYPRE=0 builds without it (direct solver only).
HYPRE ?= 1
ifeq ($(HYPRE),1)
# -isystem: hypre's and MPI's headers are not -Wstrict-prototypes clean.
HYPRE_CPPFLAGS = -DESG_WITH_HYPRE -isystem /usr/include/hypre $(MPI_ISYSTEM)
HYPRE_LIBS     = -lHYPRE $(call memo,MPI_LIBS,pkg-config --libs ompi-c)
endif

# The distributed backend (PETSc KSP on a MatMPIAIJ over the MPI ranks,
# esg_linsolve_petsc.c): off by default; PETSC=1 builds it (Debian's
# petsc-dev and its OpenMPI; scripts/deps.sh installs them only then).
PETSC ?= 0
MPI_ISYSTEM   = $(call memo,MPI_ISYSTEM,pkg-config --cflags ompi-c | sed 's/-I/-isystem /g')
PETSC_ISYSTEM = $(call memo,PETSC_ISYSTEM,pkg-config --cflags petsc | sed 's/-I/-isystem /g')
ifeq ($(PETSC),1)
PETSC_CPPFLAGS = -DESG_WITH_PETSC $(MPI_ISYSTEM) $(PETSC_ISYSTEM)
PETSC_LIBS     = $(call memo,PETSC_LIBS_PC,pkg-config --libs petsc) \
                 $(call memo,MPI_LIBS,pkg-config --libs ompi-c)
endif

CORE_SRC   := $(filter-out $(if $(filter 1,$(HYPRE)),,server/core/esg_linsolve_hypre.c) \
                $(if $(filter 1,$(PETSC)),,server/core/esg_linsolve_petsc.c),\
                $(wildcard server/core/*.c))
PROTO_SRC  := $(wildcard proto/*.c)
SERVER_SRC := $(filter-out server/esgd_main.c,$(wildcard server/*.c))
PLOT_SRC   := client/lib/esg_plot.c client/lib/esg_plot_cli.c
CLIENT_SRC := $(filter-out $(PLOT_SRC),$(wildcard client/lib/*.c))
TEST_SRC   := $(wildcard tests/test_*.c)
# Python suites (Debian's /usr/bin/python3, run from the top directory).
PY_TESTS   := $(wildcard client/python/tests/test_*.py tests/test_*.py)
BENCH_SRC  := $(wildcard bench/bench_*.c)

obj = $(patsubst %.c,$(BUILD)/%.o,$1)

# The layers, as the link lines enforce them (a program links the libraries
# it uses and what they need, nothing else; Check only in tests):
#   core    server/core: numerics, grid writers and readers, files. No sockets, no JSON
#   proto   the JSON, case, report and RPC codecs: core, cJSON, ZeroMQ
#   plot    the pictures (cairo; client/lib/esg_plot*.c): core
#   server  the daemon's modules: proto, plot, core; never the client library
#   client  libesgclient (connect, call, serve evals, case files): proto, core
LIBCORE   := $(LIB)/libesgcore.a
LIBPROTO  := $(LIB)/libesgproto.a
LIBPLOT   := $(LIB)/libesgplot.a
LIBSERVER := $(LIB)/libesgserver.a
LIBCLIENT := $(LIB)/libesgclient.a
LIBS_ALL  := $(LIBSERVER) $(LIBCLIENT) $(LIBPLOT) $(LIBPROTO) $(LIBCORE)
ESGD_LIBS   := $(LIBSERVER) $(LIBPLOT) $(LIBPROTO) $(LIBCORE)
ESG_LIBS    := $(LIBCLIENT) $(LIBPLOT) $(LIBPROTO) $(LIBCORE)
ENGINE_LIBS := $(LIBCLIENT) $(LIBPROTO) $(LIBCORE)
ESG_VERSION  := $(shell sed -n 's/^.define ESG_VERSION "\(.*\)"/\1/p' proto/esg_rpc.h)
SOMAJOR      := $(firstword $(subst ., ,$(ESG_VERSION)))
SHARED_NAMES := esgcore esgproto esgplot esgclient
SHLIBS       := $(foreach n,$(SHARED_NAMES),$(LIB)/lib$(n).so.$(ESG_VERSION))

PROGRAMS := $(if $(wildcard server/esgd_main.c),$(BIN)/esgd) $(if $(wildcard client/esg.c),$(BIN)/esg) \
            $(if $(wildcard client/esg_engine.c),$(BIN)/esg-engine) $(BIN)/esg-occt
TESTS    := $(patsubst tests/%.c,$(BUILD)/tests/%,$(TEST_SRC))
BENCHES  := $(patsubst bench/%.c,$(BUILD)/bench/%,$(BENCH_SRC))

DEPS_STAMP := $(BUILD)/.deps-ok

.PHONY: FORCE all deps test test-run test-asan test-petsc bench bench-petsc bench-cad demo clean install
all: $(PROGRAMS) $(LIBS_ALL) $(SHLIBS)

deps: $(DEPS_STAMP)
$(DEPS_STAMP): scripts/deps.sh
	@mkdir -p $(@D)
	HYPRE=$(HYPRE) PETSC=$(PETSC) sh scripts/deps.sh
	@touch $@

# Objects are rebuilt when the compile line changes (-fPIC, SAN, HYPRE...).
FLAGS_STAMP := $(BUILD)/.cflags
$(FLAGS_STAMP): FORCE | $(DEPS_STAMP)
	@mkdir -p $(@D)
	@printf '%s\n' "$(CC) $(CPPFLAGS) $(CFLAGS_ALL)" > $@.new
	@if cmp -s $@.new $@; then rm -f $@.new; else mv $@.new $@; fi
FORCE:

$(BUILD)/%.o: %.c $(FLAGS_STAMP) | $(DEPS_STAMP)
	@mkdir -p $(@D)
	$(CC) $(CPPFLAGS) $(CFLAGS_ALL) -c $< -o $@

$(LIBCORE): $(call obj,$(CORE_SRC))
$(LIBPROTO): $(call obj,$(PROTO_SRC))
$(LIBPLOT): $(call obj,$(PLOT_SRC))
$(LIBSERVER): $(call obj,$(SERVER_SRC))
$(LIBCLIENT): $(call obj,$(CLIENT_SRC))
# An archive also depends on the Makefile: a member moved to another library
# leaves no stale copy behind.
$(LIBCORE) $(LIBPROTO) $(LIBPLOT) $(LIBSERVER) $(LIBCLIENT): Makefile
$(LIB)/%.a:
	@mkdir -p $(@D)
	rm -f $@
	ar rcs $@ $(filter %.o,$^)

# Shared libraries beside the static ones: libesgX.so.VERSION with the soname
# libesgX.so.MAJOR, and the two links. Each names the libraries it uses
# (-Wl,--no-undefined: none is missing).
SH_EXTERN = $(PROTO_NEEDS) $(PLOT_NEEDS) $(CORE_NEEDS)
soname = $(firstword $(subst .so., ,$(notdir $1))).so.$(SOMAJOR)
define shlib
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_ALL) -shared -Wl,-soname,$(call soname,$@) -Wl,--no-undefined -o $@ \
	    $(filter %.o,$^) -L$(LIB) $1 $(SH_EXTERN) $(LDFLAGS)
	ln -sf $(notdir $@) $(@D)/$(call soname,$@)
	ln -sf $(notdir $@) $(@D)/$(firstword $(subst .so., ,$(notdir $@))).so
endef
$(LIB)/libesgcore.so.%: $(call obj,$(CORE_SRC))
	$(call shlib,)
$(LIB)/libesgproto.so.%: $(call obj,$(PROTO_SRC)) $(LIB)/libesgcore.so.%
	$(call shlib,-lesgcore)
$(LIB)/libesgplot.so.%: $(call obj,$(PLOT_SRC)) $(LIB)/libesgcore.so.%
	$(call shlib,-lesgcore)
$(LIB)/libesgclient.so.%: $(call obj,$(CLIENT_SRC)) $(LIB)/libesgproto.so.% $(LIB)/libesgcore.so.%
	$(call shlib,-lesgproto -lesgcore)

# $(call link,LIBRARIES,SYSTEM LIBRARIES): the objects among the
# prerequisites, then exactly these.
define link
	@mkdir -p $(@D)
	$(CC) $(CFLAGS_ALL) -o $@ $(filter %.o,$^) $1 $2 $(LDFLAGS)
endef
$(BIN)/esgd: $(call obj,server/esgd_main.c) $(ESGD_LIBS)
	$(call link,$(ESGD_LIBS),$(PROTO_NEEDS) $(PLOT_NEEDS) $(CORE_NEEDS))
$(BIN)/esg: $(call obj,client/esg.c) $(ESG_LIBS)
	$(call link,$(ESG_LIBS),$(PROTO_NEEDS) $(PLOT_NEEDS) $(CORE_NEEDS))
$(BIN)/esg-engine: $(call obj,client/esg_engine.c) $(ENGINE_LIBS)
	$(call link,$(ENGINE_LIBS),$(PROTO_NEEDS) $(CORE_NEEDS))
# bin/esg-occt (cad/): the OpenCASCADE engine. Its one C++ file is the
# boundary (cad/occt_model.h); the OCCT headers are -isystem (not -Wextra
# clean), and only the toolkits it uses are linked.
CXX       ?= g++
OCCT_INC  := /usr/include/opencascade
OCCT_LIBS := -lTKXSBase -lTKSTEP -lTKSTEPBase -lTKSTEPAttr -lTKSTEP209 -lTKIGES -lTKShHealing \
             -lTKTopAlgo -lTKGeomAlgo -lTKBRep -lTKGeomBase -lTKG3d -lTKG2d -lTKMath -lTKernel
CXXFLAGS_ALL = -std=c++17 $(OPT) -Wall -Wextra -Werror -pthread -MMD -MP -isystem $(OCCT_INC) \
               $(CXXFLAGS)
CAD_C_OBJ := $(call obj,cad/esg_occt.c cad/cad_case.c)
CAD_CXX_OBJ := $(BUILD)/cad/occt_model.o
$(BUILD)/cad/%.o: cad/%.cpp | $(DEPS_STAMP)
	@mkdir -p $(@D)
	$(CXX) -Icad $(CXXFLAGS_ALL) -c $< -o $@
$(BUILD)/cad/%.o: CPPFLAGS += -Icad
$(BIN)/esg-occt: $(CAD_C_OBJ) $(CAD_CXX_OBJ) $(ENGINE_LIBS)
	@mkdir -p $(@D)
	$(CXX) $(CXXFLAGS_ALL) -o $@ $(CAD_C_OBJ) $(CAD_CXX_OBJ) $(ENGINE_LIBS) $(PROTO_NEEDS) \
	    $(CORE_NEEDS) $(OCCT_LIBS) $(LDFLAGS)
$(BUILD)/tests/%: $(BUILD)/tests/%.o $(LIBS_ALL)
	$(call link,$(LIBS_ALL),$(CHECK_LIBS) $(PROTO_NEEDS) $(PLOT_NEEDS) $(CORE_NEEDS))
# The benchmarks use the core; bench_rpc the client library too.
$(BUILD)/bench/bench_rpc: $(BUILD)/bench/bench_rpc.o $(ENGINE_LIBS)
	$(call link,$(ENGINE_LIBS),$(PROTO_NEEDS) $(CORE_NEEDS))
$(BUILD)/bench/%: $(BUILD)/bench/%.o $(LIBCORE)
	$(call link,$(LIBCORE),$(CORE_NEEDS))

# Every test binary runs from the top directory with ESG_BIN pointing at the
# programs under test; the run fails if any test fails.
test-run: $(TESTS) $(PROGRAMS)
	@sh scripts/check-method-refs.sh
	@ESG_BIN=$(abspath $(BIN)) sh scripts/run-tests.sh $(TESTS) $(PY_TESTS)

test: test-run
	MAKE="$(MAKE)" sh scripts/check-install.sh
	$(MAKE) test-asan
	$(MAKE) test-petsc

test-asan:
	$(MAKE) BUILD=build/asan OUT=build/asan SAN=1 test-run

# The PETSc backend, in its own build: `esgd run --solver petsc` under
# mpirun -n 1, -n 2 and -n 3 against the direct solver (tests/test_petsc.sh).
test-petsc:
	$(MAKE) BUILD=build/petsc OUT=build/petsc PETSC=1 all
	ESG_BIN=$(abspath build/petsc/bin) sh tests/test_petsc.sh

bench: $(BENCHES) $(PROGRAMS)
	@for b in $(BENCHES); do echo "== $$b"; ESG_BIN=$(abspath $(BIN)) $$b || exit 1; done

# OpenCASCADE's wing.brep through the whole chain, live engine against the
# lattice route, and beside Gmsh's transfinite mesh (bench/bench_cad.sh;
# installs python3-gmsh on first use). make bench-cad [RUNS=3].
bench-cad: $(PROGRAMS)
	ESG_BIN=$(abspath $(BIN)) sh bench/bench_cad.sh $(or $(RUNS),3)

# The PETSc rows of the scaling table (bench/bench_petsc.sh): the PETSc build
# as for test-petsc, mpirun -n 1 and -n 2, beside the release esgd's direct
# and Krylov paths (not rebuilt here). make bench-petsc [MAXN=1025|2049] [BENCH_PATHS=a,b]
# [BENCH_CASES=wing|saddle] [BENCH_SIZES="1025"].
bench-petsc:
	$(MAKE) BUILD=build/petsc OUT=build/petsc PETSC=1 all
	ESG_BIN=$(abspath build/petsc/bin) ESG_RELEASE_BIN=$(abspath $(BIN)) \
	    BENCH_SIZES="$(BENCH_SIZES)" sh bench/bench_petsc.sh $(or $(MAXN),513) \
	    $(or $(BENCH_PATHS),direct,krylov+seq,petsc-n1,petsc-n2) $(BENCH_CASES)

demo: $(PROGRAMS)
	sh scripts/demo.sh

# make install [PREFIX=/usr/local] [DESTDIR=]: programs, the client library
# (with the protocol and core libraries it uses), headers under
# include/esg, esgclient.pc, man pages, and the example systemd unit under
# share/doc/esg. Checked by scripts/check-install.sh (part of `make test`).
INSTALL_HDRS = $(filter-out %_impl.h,$(wildcard client/lib/*.h proto/*.h server/core/*.h))
IDIR = $(DESTDIR)$(PREFIX)
install: $(BIN)/esgd $(BIN)/esg $(BIN)/esg-engine $(BIN)/esg-occt $(LIBCLIENT) $(LIBPLOT) \
         $(LIBPROTO) $(LIBCORE) $(SHLIBS)
	install -d $(IDIR)/bin $(IDIR)/lib/pkgconfig $(IDIR)/include/esg $(IDIR)/share/man/man1 \
	    $(IDIR)/share/doc/esg/examples
	install -m 755 $(BIN)/esgd $(BIN)/esg $(BIN)/esg-engine $(BIN)/esg-occt $(IDIR)/bin/
	install -m 644 $(LIBCLIENT) $(LIBPLOT) $(LIBPROTO) $(LIBCORE) $(IDIR)/lib/
	install -m 755 $(SHLIBS) $(IDIR)/lib/
	for n in $(SHARED_NAMES); do \
	    ln -sf lib$$n.so.$(ESG_VERSION) $(IDIR)/lib/lib$$n.so.$(SOMAJOR) && \
	    ln -sf lib$$n.so.$(ESG_VERSION) $(IDIR)/lib/lib$$n.so || exit 1; done
	install -m 644 proto/PROTOCOL.md proto/GRIDFILES.md README.md $(IDIR)/share/doc/esg/
	install -m 644 examples/*.json $(IDIR)/share/doc/esg/examples/
	install -m 644 $(INSTALL_HDRS) $(IDIR)/include/esg/
	for m in esgd esg esg-engine esg-occt; do \
	    sed 's|@PREFIX@|$(PREFIX)|g' man/$$m.1 > $(IDIR)/share/man/man1/$$m.1 || exit 1; done
	sed -e 's|@VERSION@|$(ESG_VERSION)|g' -e 's|@LIBS_PRIVATE@|$(strip $(SH_EXTERN))|g' \
	    packaging/esgclient.pc.in > $(IDIR)/lib/pkgconfig/esgclient.pc
	sed 's|/usr/local|$(PREFIX)|g' packaging/esgd.service > $(IDIR)/share/doc/esg/esgd.service

clean:
	rm -rf build bin lib out

-include $(shell find build -name '*.d' 2>/dev/null)
