/* Heap-allocation counter, loaded with LD_PRELOAD by the no-allocation tests.
   locomo_alloc_start() zeroes and arms the counter; locomo_alloc_stop() disarms it and returns the
   number of malloc/calloc/realloc/posix_memalign/aligned_alloc calls made in between (all threads). */
#define _GNU_SOURCE
#include <dlfcn.h>
#include <execinfo.h>
#include <stdatomic.h>
#include <stddef.h>
#include <stdlib.h>
#include <unistd.h>

static atomic_long count;
static atomic_int armed;

long locomo_alloc_start(void) { atomic_store(&count, 0); atomic_store(&armed, 1); return 0; }
long locomo_alloc_stop(void) { atomic_store(&armed, 0); return atomic_load(&count); }

/* With LOCOMO_ALLOC_TRACE set, each counted allocation prints a backtrace to stderr (debugging aid). */
static __thread int in_trace;
static void note(void) {
  if (!atomic_load_explicit(&armed, memory_order_relaxed) || in_trace) return;
  atomic_fetch_add(&count, 1);
  in_trace = 1;
  if (getenv("LOCOMO_ALLOC_TRACE")) {
    void* frames[24];
    int n = backtrace(frames, 24);
    backtrace_symbols_fd(frames, n, 2);
    write(2, "----\n", 5);
  }
  in_trace = 0;
}

extern void* __libc_malloc(size_t);
extern void* __libc_calloc(size_t, size_t);
extern void* __libc_realloc(void*, size_t);
extern void* __libc_memalign(size_t, size_t);

void* malloc(size_t n) { note(); return __libc_malloc(n); }
void* calloc(size_t a, size_t b) { note(); return __libc_calloc(a, b); }
void* realloc(void* p, size_t n) { note(); return __libc_realloc(p, n); }
void* aligned_alloc(size_t a, size_t n) { note(); return __libc_memalign(a, n); }
int posix_memalign(void** p, size_t a, size_t n) {
  note();
  *p = __libc_memalign(a, n);
  return *p ? 0 : 12;
}
