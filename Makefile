# Entry points for users. Each target installs what it needs, then builds.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=

PREFIX ?= /usr/local

.PHONY: demo test build configure deps bench asan fuzz install clean

# The whole paper on the built-in world (fvl demo --help); stages already done are skipped.
demo: build
	$(BUILD)/fvl demo --out out/demo

# Builds fvl and the tests only (the benchmarks are not run by any test), then runs the suite
# (CTEST_ARGS="-L unit" for the quick part).
test: configure
	cmake --build $(BUILD) -j$(JOBS) --target fvl_tests
	cd $(BUILD) && ctest --output-on-failure -j$(JOBS) $(CTEST_ARGS)

build: configure
	cmake --build $(BUILD) -j$(JOBS)

# Ninja: adding a source file rebuilds only that file (Make's generator rebuilds them all).
configure: deps
	@if grep -qs 'CMAKE_GENERATOR:INTERNAL=Unix Makefiles' $(BUILD)/CMakeCache.txt; then \
	  echo "make: $(BUILD) was configured for Make; reconfiguring it for Ninja"; rm -rf $(BUILD)/CMakeCache.txt $(BUILD)/CMakeFiles; fi
	cmake -S . -B $(BUILD) -G Ninja -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS) >/dev/null

deps:
	@bash scripts/install-deps.sh

bench: build
	$(BUILD)/fvl bench all
	$(BUILD)/fvl bench online

# PREFIX/bin/fvl and PREFIX/share/fvl (models, detector, Python module): relocatable, the binary
# finds share/fvl from its own place.
install: build
	cmake --install $(BUILD) --prefix $(PREFIX)

# Address and undefined-behaviour sanitizers over the whole test suite (tests/CMakeLists.txt sets
# their options; a report fails the test). The benchmarks are not built: no test runs them.
asan:
	$(MAKE) test BUILD=build-asan CMAKE_FLAGS="-DFVL_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo -DFVL_BUILD_BENCH=OFF"

# libFuzzer targets, one per parser, under ASan and UBSan (fuzz/README.md): builds build-fuzz with
# clang, then runs each target FUZZ_SECONDS seconds and prints executions, exec/s and findings.
FUZZ_SECONDS ?= 60
fuzz:
	@bash scripts/install-deps.sh clang libclang-rt-14-dev
	cmake -S . -B build-fuzz -G Ninja -DFVL_FUZZ=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo -DCMAKE_CXX_COMPILER=clang++ >/dev/null
	cmake --build build-fuzz -j$(JOBS)
	bash fuzz/run.sh build-fuzz $(FUZZ_SECONDS)

clean:
	rm -rf $(BUILD) build-asan build-fuzz
