# The library: one static library fvl_<layer> per folder under fvl/ (docs/ARCHITECTURE.md).
#
# The fvl_layer() calls below are the one statement of which layer may include which: they link
# the libraries, and the test layering (tests/check_layers.cmake) fails on any #include "fvl/..."
# of a layer they do not allow. PUBLIC: the layer's headers include the other layer; PRIVATE: only
# its sources do. A layer can depend only on layers declared before it, so the graph has no cycle.
function(fvl_layer name)
  cmake_parse_arguments(PARSE_ARGV 1 L "" "" "PUBLIC;PRIVATE")
  file(GLOB sources CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fvl/${name}/*.cpp)
  add_library(fvl_${name} STATIC ${sources})
  target_include_directories(fvl_${name} PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
  foreach(scope PUBLIC PRIVATE)
    foreach(dep ${L_${scope}})
      if(NOT TARGET fvl_${dep})
        message(FATAL_ERROR "layer ${name} depends on ${dep}, which is not a layer declared before it")
      endif()
      target_link_libraries(fvl_${name} ${scope} fvl_${dep})
    endforeach()
  endforeach()
  set_property(GLOBAL APPEND PROPERTY FVL_LAYERS ${name})
  set_property(GLOBAL PROPERTY FVL_LAYER_DEPS_${name} ${L_PUBLIC} ${L_PRIVATE})
endfunction()

fvl_layer(core)
# Pictures of results (PNG through OpenCV, SVG): apart from core, so core links no OpenCV.
fvl_layer(plot PRIVATE core)
# The hot GEMM and GRU kernels: libtorch tensors in, nothing of fvl.
fvl_layer(kernels)
fvl_layer(geometry)
fvl_layer(data PUBLIC geometry PRIVATE core plot)
fvl_layer(sim PUBLIC core data geometry)
fvl_layer(perception PUBLIC data geometry PRIVATE core)
fvl_layer(models PUBLIC data kernels PRIVATE core)
# The KDE of sampled futures (multimodal.cpp) sums its kernels with kernels/fast_math.hpp's exp.
fvl_layer(eval PUBLIC core data models plot PRIVATE geometry kernels)
# Training reports the validation FDE with eval's metrics.
fvl_layer(train PUBLIC data models PRIVATE core eval kernels plot)
fvl_layer(online PUBLIC core data geometry models plot)
# The one way from camera frames to predictions: perception, the online predictor, the sinks.
fvl_layer(pipeline PUBLIC core data geometry perception models online)

# Third-party libraries. libtorch's inline parallel_for is compiled with OpenMP, so the two go
# together (and every layer on the precompiled header below sees the same flags).
add_library(fvl_torch INTERFACE)
target_link_libraries(fvl_torch INTERFACE ${TORCH_LIBRARIES} OpenMP::OpenMP_CXX ${CMAKE_DL_LIBS})
target_include_directories(fvl_torch SYSTEM INTERFACE ${TORCH_INCLUDE_DIRS})
# OpenCV's imported targets carry no include directories.
add_library(fvl_opencv INTERFACE)
target_link_libraries(fvl_opencv INTERFACE ${OpenCV_LIBS})
target_include_directories(fvl_opencv SYSTEM INTERFACE ${OpenCV_INCLUDE_DIRS})

set(json nlohmann_json::nlohmann_json)
target_link_libraries(fvl_core PUBLIC ${json} PRIVATE fvl_torch fmt::fmt)
target_link_libraries(fvl_plot PRIVATE fvl_opencv fmt::fmt)
target_link_libraries(fvl_kernels PUBLIC fvl_torch)
target_link_libraries(fvl_data PUBLIC fvl_torch fvl_opencv ${json} PRIVATE fmt::fmt PkgConfig::LIBZIP)
target_link_libraries(fvl_sim PUBLIC fvl_opencv ${json} PRIVATE fmt::fmt)
target_link_libraries(fvl_perception PUBLIC fvl_opencv Eigen3::Eigen PRIVATE ${json} fmt::fmt)
# Checkpoints (checkpoint_file.hpp) are zip archives: libzip checks them before libtorch reads them.
target_link_libraries(fvl_models PUBLIC fvl_torch ${json} PRIVATE fmt::fmt PkgConfig::LIBZIP)
target_link_libraries(fvl_eval PUBLIC fvl_torch ${json} PRIVATE fmt::fmt)
# libtorch's Gloo backend of torch.distributed (c10d::ProcessGroupGloo) includes Gloo's headers.
target_link_libraries(fvl_train PUBLIC fvl_torch ${json} PRIVATE fmt::fmt gloo)
target_link_libraries(fvl_online PUBLIC fvl_opencv ${json} PRIVATE fvl_torch fmt::fmt)
target_link_libraries(fvl_pipeline PUBLIC fvl_opencv ${json} PRIVATE fvl_torch fmt::fmt)

# The version and the git commit (core/version.hpp): only core/version.cpp sees them, so a new
# commit recompiles one file. The commit header is rewritten at every build when it changed.
set(build_commit ${CMAKE_BINARY_DIR}/generated/fvl_build_commit.h)
add_custom_target(fvl_build_commit
  COMMAND ${CMAKE_COMMAND} -DSOURCE_DIR=${CMAKE_SOURCE_DIR} -DOUT=${build_commit} -P ${CMAKE_SOURCE_DIR}/cmake/build_commit.cmake
  BYPRODUCTS ${build_commit}
  COMMENT "fvl_build_commit.h: the git commit of fvl --version" VERBATIM)
add_dependencies(fvl_core fvl_build_commit)
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/fvl/core/version.cpp PROPERTIES
  COMPILE_DEFINITIONS "FVL_VERSION=\"${PROJECT_VERSION}\"" INCLUDE_DIRECTORIES ${CMAKE_BINARY_DIR}/generated)

# libtorch's headers dominate compile time; compile them once, in data (the lowest layer with
# libtorch, OpenCV and JSON). Every target above it reuses that header: fvl_reuse_pch(target).
# Even precompiled they cost each translation unit that sees them several seconds (GCC
# instantiates their templates again at the end of every one: an empty file with this header
# takes 7 s), so only the sources that include libtorch, directly or through fvl's headers, use
# it; the others (sim, perception, half the tests and apps) compile without.
set(FVL_INCLUDE_ROOTS ${CMAKE_SOURCE_DIR}/src ${CMAKE_SOURCE_DIR}/tests ${CMAKE_SOURCE_DIR}/apps/fvl CACHE INTERNAL "")
# Sets `out` to whether `file` includes libtorch, through the project's own headers as well.
function(fvl_includes_torch out file)
  get_property(known GLOBAL PROPERTY "FVL_TORCH:${file}" SET)
  if(NOT known)
    set_property(GLOBAL PROPERTY "FVL_TORCH:${file}" OFF)  # an include cycle ends here
    file(STRINGS ${file} lines REGEX "^[ \t]*#[ \t]*include")
    get_filename_component(here ${file} DIRECTORY)
    set(found OFF)
    foreach(line ${lines})
      if(line MATCHES "<(torch|ATen|c10)/")
        set(found ON)
      elseif(line MATCHES "[<\"]([^>\"]+)[>\"]")
        set(name ${CMAKE_MATCH_1})
        foreach(root ${here} ${FVL_INCLUDE_ROOTS})
          if(EXISTS ${root}/${name} AND NOT IS_DIRECTORY ${root}/${name})
            fvl_includes_torch(sub ${root}/${name})
            if(sub)
              set(found ON)
            endif()
            break()
          endif()
        endforeach()
      endif()
      if(found)
        break()
      endif()
    endforeach()
    set_property(GLOBAL PROPERTY "FVL_TORCH:${file}" ${found})
  endif()
  get_property(value GLOBAL PROPERTY "FVL_TORCH:${file}")
  set(${out} ${value} PARENT_SCOPE)
endfunction()
# The target's sources that do not include libtorch skip the precompiled header.
function(fvl_skip_pch_without_torch target)
  get_target_property(sources ${target} SOURCES)
  get_target_property(dir ${target} SOURCE_DIR)
  foreach(src ${sources})
    get_filename_component(path ${src} ABSOLUTE BASE_DIR ${dir})
    fvl_includes_torch(torch ${path})
    if(NOT torch)
      set_source_files_properties(${path} TARGET_DIRECTORY ${target} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
    endif()
  endforeach()
endfunction()
target_precompile_headers(fvl_data PRIVATE <torch/torch.h> <opencv2/core.hpp> <nlohmann/json.hpp>)
fvl_skip_pch_without_torch(fvl_data)
function(fvl_reuse_pch target)
  target_precompile_headers(${target} REUSE_FROM fvl_data)
  fvl_skip_pch_without_torch(${target})
endfunction()
foreach(layer sim perception models eval train online pipeline)
  fvl_reuse_pch(fvl_${layer})
endforeach()

# Unity builds: a target's sources compile in batches of a few files, one translation unit each.
# With libtorch the batch pays the instantiation at the end of a unit (above) once instead of once
# per file. Sources with and without libtorch batch apart, so the latter stay without the
# precompiled header. Names in a file's anonymous namespace must therefore be unique within its
# target. -DFVL_UNITY_BUILD=OFF compiles file by file (a change then recompiles one file only).
option(FVL_UNITY_BUILD "Compile each target's sources in batches of a few files" ON)
set(FVL_UNITY_TORCH_BATCH 4 CACHE STRING "Sources with libtorch per unity batch")
set(FVL_UNITY_PLAIN_BATCH 8 CACHE STRING "Sources without libtorch per unity batch")
function(fvl_unity target)
  if(NOT FVL_UNITY_BUILD)
    return()
  endif()
  get_target_property(sources ${target} SOURCES)
  get_target_property(dir ${target} SOURCE_DIR)
  set(n_torch 0)
  set(n_plain 0)
  foreach(src ${sources})
    get_filename_component(path ${src} ABSOLUTE BASE_DIR ${dir})
    if(NOT path MATCHES "\\.cpp$")
      continue()
    endif()
    fvl_includes_torch(torch ${path})
    if(torch)
      math(EXPR group "${n_torch} / ${FVL_UNITY_TORCH_BATCH}")
      set(group torch${group})
      math(EXPR n_torch "${n_torch} + 1")
    else()
      math(EXPR group "${n_plain} / ${FVL_UNITY_PLAIN_BATCH}")
      set(group plain${group})
      math(EXPR n_plain "${n_plain} + 1")
    endif()
    set_source_files_properties(${path} TARGET_DIRECTORY ${target} PROPERTIES UNITY_GROUP ${group})
  endforeach()
  set_target_properties(${target} PROPERTIES UNITY_BUILD ON UNITY_BUILD_MODE GROUP)
  # GCC warns of a class that uses a type of an anonymous namespace when the class is in a header
  # (each includer would define it differently); a batch includes each .cpp once, as a header.
  target_compile_options(${target} PRIVATE -Wno-subobject-linkage)
  # CMake gives a unity file the target's precompiled header whatever its members say.
  get_target_property(binary_dir ${target} BINARY_DIR)
  if(n_plain GREATER 0)
    math(EXPR last "(${n_plain} - 1) / ${FVL_UNITY_PLAIN_BATCH}")
    foreach(i RANGE ${last})
      set_source_files_properties(${binary_dir}/CMakeFiles/${target}.dir/Unity/unity_plain${i}_cxx.cxx
                                  TARGET_DIRECTORY ${target} PROPERTIES SKIP_PRECOMPILE_HEADERS ON)
    endforeach()
  endif()
endfunction()
# kernels/ stays file by file: its files hold per-function target attributes and the hot loops,
# whose inlining a bigger unit could change.
foreach(layer core plot geometry data sim perception models eval train online pipeline)
  fvl_unity(fvl_${layer})
endforeach()

# The whole library, for the apps, tests and benchmarks: every layer, and the libraries they call
# themselves.
add_library(fvl INTERFACE)
get_property(layers GLOBAL PROPERTY FVL_LAYERS)
list(TRANSFORM layers PREPEND fvl_)
target_link_libraries(fvl INTERFACE ${layers} fvl_torch fvl_opencv ${json} fmt::fmt Eigen3::Eigen)
# The model families register themselves from their own files (models/registry.hpp), which nothing
# else calls: the models layer is linked whole, so that the linker drops none of them.
target_link_options(fvl INTERFACE "LINKER:--whole-archive,$<TARGET_FILE:fvl_models>,--no-whole-archive")
