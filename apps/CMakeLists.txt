# The `fvl` command line: one thin file per subcommand over the library.
file(GLOB FVL_APP_SOURCES CONFIGURE_DEPENDS ${CMAKE_CURRENT_SOURCE_DIR}/fvl/*.cpp)
add_executable(fvl_cli ${FVL_APP_SOURCES})
set_target_properties(fvl_cli PROPERTIES OUTPUT_NAME fvl RUNTIME_OUTPUT_DIRECTORY ${CMAKE_BINARY_DIR})
target_link_libraries(fvl_cli PRIVATE fvl CLI11::CLI11)
fvl_reuse_pch(fvl_cli)
