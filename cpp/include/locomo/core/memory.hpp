// Memory placement hints for the per-node data of long horizons.
#pragma once

namespace locomo {

/// Asks the kernel to back the heap from `lowest` up to the current program break with 2 MB pages
/// (Linux transparent huge pages: MADV_HUGEPAGE for later page faults, MADV_COLLAPSE, Linux ≥ 6.1, for
/// the pages already there). A solve sweeps every node's data (a few hundred KB each, in many small
/// buffers) three times per iteration, so 4 KB pages make it TLB-bound. Only a hint: it changes no
/// value, failures are ignored, and LOCOMO_HUGE_PAGES=0 in the environment turns it off.
void advise_huge_pages(const void* lowest);

}  // namespace locomo
