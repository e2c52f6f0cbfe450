// Linked into the tests that run fvl (tests/CMakeLists.txt): their run_cli() runs fvl's commands
// in forks of the test program (forked_cli.cpp).
#include "cli.hpp"
#include "support/test_support.hpp"

namespace {
[[maybe_unused]] const bool kForkedCli = (fvl::test::run_cli_in_forks(&fvl::cli::run), true);
}  // namespace
