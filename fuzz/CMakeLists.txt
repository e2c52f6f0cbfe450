# libFuzzer targets, one per parser (make fuzz; see fuzz/README.md). Configured alone
# (-DFVL_FUZZ=ON with clang): the top-level CMakeLists.txt then builds nothing else, and only the
# library sources the parsers need are compiled (no libtorch), instrumented with ASan and UBSan.
# Checkpoints have no target: libtorch's headers do not compile with Debian 12's clang 14 in C++20
# (c10::IValue is incomplete where std::vector needs it), so they are covered by the mutation test
# tests/test_fuzz_regressions.cpp under the gcc build instead (fuzz/README.md).
if(NOT CMAKE_CXX_COMPILER_ID MATCHES "Clang")
  message(FATAL_ERROR "FVL_FUZZ needs clang (libFuzzer): configure with -DCMAKE_CXX_COMPILER=clang++")
endif()

find_package(OpenCV REQUIRED COMPONENTS core imgproc imgcodecs video optflow)
find_package(Eigen3 REQUIRED NO_MODULE)
find_package(nlohmann_json REQUIRED)
find_package(fmt REQUIRED)
find_package(PkgConfig REQUIRED)
pkg_check_modules(LIBZIP REQUIRED IMPORTED_TARGET libzip)

# Every UBSan finding stops the run (a crash libFuzzer reports and saves), not a warning.
set(FVL_FUZZ_SANITIZE -fsanitize=address,undefined -fno-sanitize-recover=all -fno-omit-frame-pointer)
set(SRC ${CMAKE_SOURCE_DIR}/src/fvl)

# The parsers and what they call; instrumented for coverage (fuzzer-no-link) as well.
add_library(fvl_fuzz_parsers STATIC
  ${SRC}/core/io.cpp ${SRC}/core/launcher.cpp ${SRC}/core/stop.cpp ${SRC}/core/text.cpp
  ${SRC}/data/detections.cpp ${SRC}/data/flo.cpp ${SRC}/data/kitti.cpp ${SRC}/data/npz.cpp ${SRC}/data/store.cpp
  ${SRC}/data/track.cpp
  ${SRC}/geometry/box.cpp ${SRC}/geometry/camera.cpp ${SRC}/geometry/ego_motion.cpp
  ${SRC}/geometry/roi_grid.cpp
  ${SRC}/perception/flow.cpp ${SRC}/perception/odometry.cpp
  ${SRC}/sim/camera_rig.cpp ${SRC}/sim/motion_field.cpp ${SRC}/sim/path.cpp
  ${SRC}/sim/scene.cpp)
target_include_directories(fvl_fuzz_parsers PUBLIC ${CMAKE_SOURCE_DIR}/src)
target_include_directories(fvl_fuzz_parsers SYSTEM PUBLIC ${OpenCV_INCLUDE_DIRS})
target_compile_options(fvl_fuzz_parsers PUBLIC ${FVL_FUZZ_SANITIZE} -fsanitize=fuzzer-no-link)
target_link_options(fvl_fuzz_parsers PUBLIC -fsanitize=address,undefined)
target_link_libraries(fvl_fuzz_parsers PUBLIC ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json
                                              fmt::fmt PkgConfig::LIBZIP)

set(FVL_FUZZ_TARGETS kitti_labels kitti_tracks kitti_calib kitti_oxts detections pose_file ground_pose can_csv
                     camera_json npz store flo slurm_nodelist)
foreach(name ${FVL_FUZZ_TARGETS})
  add_executable(fuzz_${name} fuzz_${name}.cpp)
  target_link_libraries(fuzz_${name} PRIVATE fvl_fuzz_parsers)
  target_link_options(fuzz_${name} PRIVATE -fsanitize=fuzzer)
endforeach()

# Writes the seed corpora from each format's writer and from samples of the data folder, docs/DATA.md (run.sh runs it).
add_executable(fuzz_make_seeds make_seeds.cpp)
target_link_libraries(fuzz_make_seeds PRIVATE fvl_fuzz_parsers)

# The list fuzz/run.sh runs.
file(WRITE ${CMAKE_BINARY_DIR}/fuzz_targets.txt "${FVL_FUZZ_TARGETS}")
