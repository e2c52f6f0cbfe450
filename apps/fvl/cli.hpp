#pragma once
// The whole fvl command line as a function, so that a program other than fvl's main can run it:
// the tests run fvl's commands in forks of themselves (tests/support), each as a fresh process
// that has paid libtorch's start-up once.

namespace fvl::cli {

/// Parses `argv` (argv[0] is the program) and runs the subcommand: the process's exit status
/// (0, 1 on a failure, 2 on bad input, 128 + N when stopped by signal N). Call it once per process:
/// it installs the progress sink, the thread count and the stop handlers.
int run(int argc, char** argv);

}  // namespace fvl::cli
