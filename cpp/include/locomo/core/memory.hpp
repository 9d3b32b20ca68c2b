// Memory placement hints for the per-node data of long horizons.
#pragma once

#include <vector>

namespace locomo {

/// Asks the kernel to back the heap span of a problem's or solver's per-node data with 2 MB pages
/// (Linux transparent huge pages: MADV_HUGEPAGE for later page faults, MADV_COLLAPSE, Linux ≥ 6.1, for
/// the pages already there). A solve sweeps every node's data (a few hundred KB each, in many small
/// buffers) three times per iteration, so 4 KB pages make it TLB-bound. The span runs from the lowest
/// to the highest of the given buffer addresses, plus one node's share past the highest (its buffers
/// follow it), within the program break. Only a hint: it changes no value, failures are ignored, and
/// LOCOMO_HUGE_PAGES=0 in the environment turns it off.
void advise_huge_pages(const std::vector<const void*>& node_buffers);

}  // namespace locomo
