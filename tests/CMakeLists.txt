find_package(GTest REQUIRED)
# The support is an object library so that every test program links its working-folder check
# (test_support.cpp).
add_library(fvl_test_support OBJECT support/test_support.cpp support/forked_cli.cpp)
target_include_directories(fvl_test_support PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# Paths of this checkout only in test_support.cpp, so the test files compile alike in any checkout.
target_compile_definitions(fvl_test_support PRIVATE FVL_CLI_PATH="$<TARGET_FILE:fvl_cli>"
                                                    FVL_SOURCE_DIR="${CMAKE_SOURCE_DIR}"
                                                    FVL_BUILD_DIR="${CMAKE_BINARY_DIR}"
                                                    FVL_TEST_DATA_DIR="${FVL_TEST_DATA_DIR}")
if(FVL_SANITIZE)
  target_compile_definitions(fvl_test_support PRIVATE FVL_SANITIZED=1)
endif()
target_link_libraries(fvl_test_support PUBLIC fvl GTest::gtest)

# The tests that run fvl (run_cli) link its commands, and run them in forks of themselves rather
# than paying the binary's start-up per command (support/forked_cli.cpp).
add_library(fvl_test_forked_cli OBJECT support/cli_in_process.cpp)
target_link_libraries(fvl_test_forked_cli PUBLIC fvl_cli_commands fvl_test_support)

# Labels: `ctest -L unit` runs the tests of one concern in-process (under a minute in all, -j2);
# -L e2e those that run the fvl program end to end (simulate, extract, train, predict, install,
# the launchers); -L slow the longest of them (a minute or more each on 2 quiet cores).
set(FVL_E2E_TESTS
    test_cli_eval test_ego_model test_eval_plots test_hevi_import test_install test_perception_accuracy
    test_perception_detector_kitti test_perception_extract test_perception_frame_source test_perception_tracking
    test_perception_vo test_pipeline_run test_pretrained_models test_shard test_sim_export test_train_cli test_train_eval)
set(FVL_SLOW_TESTS test_cli_bad_inputs test_demo test_real_video_e2e test_reliability test_train_distributed)
# COST: ctest -j starts the costliest first, so that a fresh build (no timings of earlier runs)
# does not end on one long test running alone.
function(fvl_test_labels name)
  if(name IN_LIST FVL_SLOW_TESTS)
    set_tests_properties(${name} PROPERTIES LABELS "e2e;slow" COST 100)
  elseif(name IN_LIST FVL_E2E_TESTS)
    set_tests_properties(${name} PROPERTIES LABELS e2e COST 10)
  else()
    set_tests_properties(${name} PROPERTIES LABELS unit COST 1)
  endif()
endfunction()

# make test builds this target: fvl and every test, not the benchmarks.
add_custom_target(fvl_tests)
add_dependencies(fvl_tests fvl_cli)

# The test files build into two programs, those that run fvl (run_cli) and the others, each
# compiled in unity batches (src/CMakeLists.txt: a test file's anonymous-namespace names must be
# unique within its program). Every file is still a CTest entry of its own, a process that runs
# only that file's test suites (--gtest_filter), so a crash in one concern hides no other and
# `ctest -R test_metrics` works as before; test_bundles checks that every test runs exactly once.
file(GLOB FVL_TEST_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/test_*.cpp)
set(FVL_TEST_BUNDLES fvl_test_cli fvl_test_lib)
set(fvl_test_cli_sources)
set(fvl_test_lib_sources)
foreach(src ${FVL_TEST_SOURCES})
  file(READ ${src} test_source)
  if(test_source MATCHES "run_cli\\(")
    list(APPEND fvl_test_cli_sources ${src})
  else()
    list(APPEND fvl_test_lib_sources ${src})
  endif()
endforeach()
foreach(bundle ${FVL_TEST_BUNDLES})
  add_executable(${bundle} ${${bundle}_sources})
  add_dependencies(fvl_tests ${bundle})
  target_link_libraries(${bundle} PRIVATE fvl_test_support GTest::gtest GTest::gtest_main)
  fvl_reuse_pch(${bundle})
  fvl_unity(${bundle})
  # The tests are thin glue around the library (which stays -O3); -O1 compiles each about 15%
  # faster (test_train_cli.cpp: 13.7 s against 16.3 s), and keeps the -O3 header valid for them.
  target_compile_options(${bundle} PRIVATE $<$<CONFIG:Release>:-O1>)
  add_dependencies(${bundle} fvl_cli)
endforeach()
target_link_libraries(fvl_test_cli PRIVATE fvl_test_forked_cli fvl_cli_commands)

# Sets `out` to the gtest filter of a test file's suites: TEST, TEST_F and TEST_P suites by name,
# the latter also under their instantiation's prefix (Prefix/Suite.Test/N).
function(fvl_test_filter out src)
  file(STRINGS ${src} lines REGEX "^[ \t]*(TEST|TEST_F|TEST_P|TYPED_TEST|TYPED_TEST_P)\\([ \t]*[A-Za-z0-9_]+")
  set(suites)
  foreach(line ${lines})
    string(REGEX MATCH "\\([ \t]*([A-Za-z0-9_]+)" ignored "${line}")
    list(APPEND suites ${CMAKE_MATCH_1})
  endforeach()
  list(REMOVE_DUPLICATES suites)
  if(NOT suites)
    message(FATAL_ERROR "${src}: no TEST, TEST_F or TEST_P found")
  endif()
  set(filter)
  foreach(suite ${suites})
    list(APPEND filter "${suite}.*" "*/${suite}.*")
  endforeach()
  string(JOIN ":" filter ${filter})
  set(${out} ${filter} PARENT_SCOPE)
endfunction()

set(fvl_test_entries)
foreach(bundle ${FVL_TEST_BUNDLES})
  foreach(src ${${bundle}_sources})
    get_filename_component(name ${src} NAME_WE)
    fvl_test_filter(filter ${src})
    set(FVL_TEST_FILTER_${name} ${filter})
    set(FVL_TEST_BUNDLE_${name} ${bundle})
    # One CTest entry per file: every process pays libtorch's start-up once, not per test.
    add_test(NAME ${name} COMMAND ${bundle} --gtest_color=no --gtest_filter=${filter})
    set_tests_properties(${name} PROPERTIES TIMEOUT 900)
    fvl_test_labels(${name})
    list(APPEND fvl_test_entries "${bundle}=${filter}")
  endforeach()
endforeach()
# Every test of the two programs belongs to exactly one entry above.
string(JOIN "|" fvl_test_entries ${fvl_test_entries})
add_test(NAME test_bundles COMMAND ${CMAKE_COMMAND} "-DPROGRAMS=$<TARGET_FILE:fvl_test_cli>;$<TARGET_FILE:fvl_test_lib>"
                                   "-DENTRIES=${fvl_test_entries}" -P ${CMAKE_CURRENT_SOURCE_DIR}/check_bundles.cmake)
set_tests_properties(test_bundles PROPERTIES LABELS unit)

# The same kernel tests as on a CPU without AVX-512 (CI machines may lack it): the BLAS path only.
if(DEFINED FVL_TEST_FILTER_test_models_gru_kernels)
  set(bundle ${FVL_TEST_BUNDLE_test_models_gru_kernels})
  add_test(NAME test_models_gru_kernels_no_avx512 COMMAND ${bundle} --gtest_color=no
           --gtest_filter=${FVL_TEST_FILTER_test_models_gru_kernels})
  set_tests_properties(test_models_gru_kernels_no_avx512 PROPERTIES ENVIRONMENT FVL_NO_AVX512=1 TIMEOUT 900 LABELS unit)
  # And as on a CPU with AVX-512 but without AVX512-BF16: --precision bf16 runs the fp32 kernels.
  add_test(NAME test_models_gru_kernels_no_bf16 COMMAND ${bundle} --gtest_color=no
           --gtest_filter=GemmBf16.*:Bf16Switch.*:GruKernels.Bf16*)
  set_tests_properties(test_models_gru_kernels_no_bf16 PROPERTIES ENVIRONMENT FVL_NO_AVX512_BF16=1 TIMEOUT 900 LABELS unit)
endif()

# The layering test: every #include "fvl/..." against the layer graph of src/CMakeLists.txt.
get_property(layers GLOBAL PROPERTY FVL_LAYERS)
set(graph)
foreach(layer ${layers})
  get_property(deps GLOBAL PROPERTY FVL_LAYER_DEPS_${layer})
  string(JOIN "," deps ${deps})
  list(APPEND graph "${layer}:${deps}")
endforeach()
string(JOIN "|" graph ${graph})
add_test(NAME test_layering COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR}/src/fvl "-DGRAPH=${graph}"
                                    -P ${CMAKE_CURRENT_SOURCE_DIR}/check_layers.cmake)
set_tests_properties(test_layering PROPERTIES LABELS unit)

# make asan: the sanitizers' settings for every test and the fvl processes the tests start, which
# inherit them. LeakSanitizer runs too, with no suppressions.
if(FVL_SANITIZE)
  get_property(fvl_tests DIRECTORY PROPERTY TESTS)
  set(fvl_sanitizer_env
      "ASAN_OPTIONS=detect_stack_use_after_return=0:check_initialization_order=1:strict_init_order=1"
      "UBSAN_OPTIONS=print_stacktrace=1:halt_on_error=1"
      # fvl's commands as processes of their own, so that LeakSanitizer checks each at its exit.
      "FVL_TEST_CLI=exec")
  foreach(t ${fvl_tests})
    # Several times slower under the sanitizers.
    set_property(TEST ${t} APPEND PROPERTY ENVIRONMENT ${fvl_sanitizer_env})
    set_property(TEST ${t} PROPERTY TIMEOUT 3600)
  endforeach()
endif()
