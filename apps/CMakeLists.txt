# The `fvl` command line: one thin file per subcommand over the library. The commands are an
# object library of their own so that the tests that run fvl link them too (tests/CMakeLists.txt).
file(GLOB FVL_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fvl/*.cpp)
list(REMOVE_ITEM FVL_APP_SOURCES ${CMAKE_CURRENT_SOURCE_DIR}/fvl/main.cpp)
add_library(fvl_cli_commands OBJECT ${FVL_APP_SOURCES})
target_link_libraries(fvl_cli_commands PUBLIC fvl CLI11::CLI11)
target_include_directories(fvl_cli_commands INTERFACE ${CMAKE_CURRENT_SOURCE_DIR}/fvl)
fvl_reuse_pch(fvl_cli_commands)
fvl_unity(fvl_cli_commands)

add_executable(fvl_cli fvl/main.cpp)
set_target_properties(fvl_cli PROPERTIES OUTPUT_NAME fvl RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_link_libraries(fvl_cli PRIVATE fvl_cli_commands)
