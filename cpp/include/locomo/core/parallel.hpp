// Exceptions thrown inside an OpenMP region must not leave it (std::terminate: the process aborts).
// ThreadExceptions keeps the first one; the region's owner rethrows it once the region has ended.
#pragma once

#include <atomic>
#include <exception>
#include <mutex>

namespace locomo {

class ThreadExceptions {
 public:
  /// Runs f(), keeping the first exception of any thread instead of letting it escape.
  template <class F>
  void run(F&& f) noexcept {
    try {
      f();
    } catch (...) {
      std::lock_guard<std::mutex> lock(mutex_);
      if (!first_) first_ = std::current_exception();
      failed_.store(true, std::memory_order_release);
    }
  }
  bool failed() const { return failed_.load(std::memory_order_acquire); }
  /// After the region: rethrows the first exception, if any.
  void rethrow() {
    if (first_) std::rethrow_exception(first_);
  }

 private:
  std::mutex mutex_;
  std::exception_ptr first_;
  std::atomic<bool> failed_{false};
};

}  // namespace locomo
