#include "fvl/core/threads.hpp"

#include <dlfcn.h>

#include <thread>

#include <ATen/Parallel.h>

namespace fvl {
namespace {
int g_threads = 1;
}

bool set_blas_threads(int threads) {
  using SetFn = void (*)(int);
  // OpenBLAS is chosen at run time through Debian's alternatives, so look the symbol up.
  auto fn = reinterpret_cast<SetFn>(::dlsym(RTLD_DEFAULT, "openblas_set_num_threads"));
  if (!fn) return false;
  fn(threads);
  return true;
}

void configure_threads(int threads) {
  if (threads <= 0) threads = static_cast<int>(std::max(1u, std::thread::hardware_concurrency()));
  g_threads = threads;
  at::set_num_threads(threads);
  set_blas_threads(1);
}

int compute_threads() { return g_threads; }

}  // namespace fvl
