// fvl: future vehicle localization in egocentric video (Yao et al., ICRA 2019), in C++.
#include "cli.hpp"

int main(int argc, char** argv) { return fvl::cli::run(argc, argv); }
