# One library, split by concern into the folders under fvl/ (see docs/ARCHITECTURE.md).
file(GLOB_RECURSE FVL_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fvl/*.cpp)
add_library(fvl STATIC ${FVL_SOURCES})
target_include_directories(fvl PUBLIC ${CMAKE_CURRENT_SOURCE_DIR})
# Only core/paths.cpp sees the path: other files then compile alike in any checkout.
set_source_files_properties(${CMAKE_CURRENT_SOURCE_DIR}/fvl/core/paths.cpp PROPERTIES
  COMPILE_DEFINITIONS "FVL_SHARED_DIR=\"${FVL_SHARED_DIR}\";FVL_MODELS_DIR=\"${FVL_MODELS_DIR}\"")
target_link_libraries(fvl PUBLIC
  ${TORCH_LIBRARIES} gloo ${OpenCV_LIBS} Eigen3::Eigen nlohmann_json::nlohmann_json
  fmt::fmt PkgConfig::LIBZIP OpenMP::OpenMP_CXX ${CMAKE_DL_LIBS})
target_include_directories(fvl SYSTEM PUBLIC ${TORCH_INCLUDE_DIRS} ${OpenCV_INCLUDE_DIRS})
# libtorch's headers dominate compile time; compile them once.
target_precompile_headers(fvl PRIVATE <torch/torch.h> <opencv2/core.hpp> <nlohmann/json.hpp>)
