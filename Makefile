# Entry points for users. Each target installs what it needs, then builds.
BUILD ?= build
JOBS ?= $(shell nproc)
CMAKE_FLAGS ?=

.PHONY: demo test build deps bench asan clean

# Until the built-in world lands: the baselines of Table II on the real KITTI validation tracks.
demo: build
	$(BUILD)/fvl eval --data ../shared/data/kitti-tracking --models linear,constaccel --json out/demo/eval.json

test: build
	cd $(BUILD) && ctest --output-on-failure -j$(JOBS) $(CTEST_ARGS)

build: deps
	cmake -S . -B $(BUILD) -DCMAKE_BUILD_TYPE=Release $(CMAKE_FLAGS) >/dev/null
	cmake --build $(BUILD) -j$(JOBS)

deps:
	@bash scripts/install-deps.sh

bench: export FVL_BENCH_DEPS=1
bench: build
	$(BUILD)/fvl bench all

# Address and undefined-behaviour sanitizers over the whole test suite.
asan:
	$(MAKE) test BUILD=build-asan CMAKE_FLAGS="-DFVL_SANITIZE=ON -DCMAKE_BUILD_TYPE=RelWithDebInfo"

clean:
	rm -rf $(BUILD) build-asan
