cmake_minimum_required(VERSION 3.25)
project(fvl VERSION 0.5.0 LANGUAGES CXX)  # CHANGELOG.md; fvl --version

set(CMAKE_CXX_STANDARD 20)
set(CMAKE_CXX_STANDARD_REQUIRED ON)
set(CMAKE_EXPORT_COMPILE_COMMANDS ON)
if(NOT CMAKE_BUILD_TYPE)
  set(CMAKE_BUILD_TYPE Release)
endif()

option(FVL_SANITIZE "Build with AddressSanitizer and UndefinedBehaviorSanitizer" OFF)
option(FVL_BUILD_TESTS "Build the unit tests" ON)
option(FVL_BUILD_BENCH "Build the benchmarks" ON)
option(FVL_FUZZ "Build only the libFuzzer targets of fuzz/ (clang; make fuzz)" OFF)

add_compile_options(-Wall -Wextra)
# __FILE__ (in libtorch's TORCH_CHECK, assert) names sources relative to the tree, so no binary
# holds the path it was built in (ccache still shares objects between checkouts).
add_compile_options(-fmacro-prefix-map=${CMAKE_SOURCE_DIR}/=)
if(FVL_SANITIZE)
  # A UBSan report aborts the test (by default it only prints, and the test passes).
  add_compile_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined -fno-omit-frame-pointer)
  add_link_options(-fsanitize=address,undefined -fno-sanitize-recover=undefined)
endif()

# The fuzz build (make fuzz) is a build of its own: fuzz/ compiles the sources it needs.
if(FVL_FUZZ)
  add_subdirectory(fuzz)
  return()
endif()

# gold (binutils) links each of the ~50 test programs in a sixth of ld.bfd's CPU time (0.3 s
# against 1.6 s for one of them).
include(CheckLinkerFlag)
check_linker_flag(CXX -fuse-ld=gold FVL_HAVE_GOLD)
if(FVL_HAVE_GOLD)
  add_link_options(-fuse-ld=gold)
endif()

find_package(Torch REQUIRED)
# libtorch's Gloo backend of torch.distributed (c10d::ProcessGroupGloo) includes Gloo's headers.
find_package(Gloo CONFIG REQUIRED)
find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs videoio video calib3d features2d optflow dnn freetype highgui)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(CLI11 REQUIRED)
find_package(nlohmann_json REQUIRED)
find_package(fmt REQUIRED)
# Debian's libzip CMake config wants the zipcmp tools installed; pkg-config needs only the library.
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)
find_package(OpenMP REQUIRED)

# The data folder the tests read when FVL_DATA_DIR is not set (docs/DATA.md; tests that need it
# skip when it is absent). Only the tests see it: fvl itself takes --data-dir or FVL_DATA_DIR.
set(FVL_TEST_DATA_DIR "${CMAKE_SOURCE_DIR}/../shared/data" CACHE PATH "Data folder of the tests (docs/DATA.md)")

# What fvl ships beside its binary, found at run time from the binary's own place (core/paths.hpp):
# <prefix>/share/fvl/{models,bench,python}. The build folder mirrors that layout with links to the
# source tree, so build/fvl runs as the installed one does.
set(FVL_SHARE_FOLDERS models bench python)
foreach(d ${FVL_SHARE_FOLDERS})
  file(MAKE_DIRECTORY ${CMAKE_BINARY_DIR}/share/fvl)
  if(NOT EXISTS ${CMAKE_BINARY_DIR}/share/fvl/${d})
    file(CREATE_LINK ${CMAKE_SOURCE_DIR}/${d} ${CMAKE_BINARY_DIR}/share/fvl/${d} SYMBOLIC)
  endif()
endforeach()

add_subdirectory(src)
add_subdirectory(apps)
if(FVL_BUILD_TESTS)
  enable_testing()
  add_subdirectory(tests)
endif()
if(FVL_BUILD_BENCH)
  add_subdirectory(bench)
endif()

# cmake --install build --prefix P (make install PREFIX=P): P/bin/fvl and P/share/fvl, relocatable
# (the binary finds share/fvl from its own place, and links only system libraries).
include(GNUInstallDirs)
install(TARGETS fvl_cli RUNTIME DESTINATION ${CMAKE_INSTALL_BINDIR})
install(DIRECTORY models/ DESTINATION ${CMAKE_INSTALL_DATADIR}/fvl/models)
install(FILES bench/reference_rnn_ed.py DESTINATION ${CMAKE_INSTALL_DATADIR}/fvl/bench)
install(FILES python/fvl_torch.py DESTINATION ${CMAKE_INSTALL_DATADIR}/fvl/python)
install(FILES LICENSE NOTICE README.md CHANGELOG.md CITATION.cff DESTINATION ${CMAKE_INSTALL_DOCDIR})
