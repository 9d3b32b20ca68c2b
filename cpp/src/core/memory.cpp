// Huge-page hints for the per-node data of long horizons.
#if defined(__linux__)
#include <sys/mman.h>
#include <unistd.h>
#endif
#include <algorithm>
#include <cstdint>
#include <cstdlib>
#include <string>

#include "locomo/core/memory.hpp"

namespace locomo {

void advise_huge_pages(const std::vector<const void*>& node_buffers) {
#if defined(__linux__) && defined(MADV_HUGEPAGE)
  const char* env = std::getenv("LOCOMO_HUGE_PAGES");
  if ((env && std::string(env) == "0") || node_buffers.empty()) return;
  std::uintptr_t low = UINTPTR_MAX, high = 0;
  for (const void* p : node_buffers) {
    low = std::min(low, reinterpret_cast<std::uintptr_t>(p));
    high = std::max(high, reinterpret_cast<std::uintptr_t>(p));
  }
  high += (high - low) / node_buffers.size() + (std::uintptr_t(1) << 20);  // the last node's buffers
  constexpr std::uintptr_t huge = std::uintptr_t(1) << 21;  // 2 MB, aligned ranges only
  const std::uintptr_t brk = reinterpret_cast<std::uintptr_t>(sbrk(0));
  const std::uintptr_t begin = (low + huge - 1) & ~(huge - 1);
  const std::uintptr_t end = std::min(high, brk) & ~(huge - 1);
  if (!(begin < end) || brk < low) return;  // too small, or not in the brk heap
  void* start = reinterpret_cast<void*>(begin);
  if (madvise(start, end - begin, MADV_HUGEPAGE) != 0) return;
  constexpr int collapse = 25;  // MADV_COLLAPSE, missing from older headers
  madvise(start, end - begin, collapse);
#else
  (void)node_buffers;
#endif
}

}  // namespace locomo
