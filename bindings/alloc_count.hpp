// Counting heap allocations from the bindings (tests run the process with the counter preloaded).
#pragma once

#include <dlfcn.h>

namespace locomo {

/// Heap allocations made by fn(), counted by the LD_PRELOAD-ed counter (-1 if it is not loaded).
template <class F>
long count_allocations(F&& fn) {
  using Fn = long (*)();
  auto start = reinterpret_cast<Fn>(dlsym(RTLD_DEFAULT, "locomo_alloc_start"));
  auto stop = reinterpret_cast<Fn>(dlsym(RTLD_DEFAULT, "locomo_alloc_stop"));
  if (!start || !stop) return -1;
  start();
  fn();
  return stop();
}

}  // namespace locomo
