// 64-byte aligned std::vector storage for the structure-of-arrays columns, each followed by
// kGuardBytes that nothing uses. The guard keeps a core's hardware prefetcher, running on past
// the end of one column, off the first lines of the next one: on two threads those belong to
// the other thread's share, and every line it pulled over had to be taken back (measured with
// build/bench/batchnav_chunk_times: the first chunk of thread 0's share ran at 1.4-2.0 x its
// usual time without the guard, 1.05 x with it; docs/BENCHMARKS.md). The sanitizer build, and
// a build with -DBATCHNAV_COLUMN_GUARD=OFF, leave it out, so AddressSanitizer sees a column's
// real end.
#pragma once

#include <cstddef>
#include <limits>
#include <new>
#include <vector>

namespace batchnav {

template <class T>
struct AlignedAllocator {
  using value_type = T;
  static constexpr std::align_val_t kAlign{64};
  AlignedAllocator() = default;
  template <class U>
  AlignedAllocator(const AlignedAllocator<U>&) {}
#if defined(__SANITIZE_ADDRESS__) || defined(BATCHNAV_NO_COLUMN_GUARD)
  static constexpr std::size_t kGuardBytes = 0;
#else
  static constexpr std::size_t kGuardBytes = 4096;
#endif
  T* allocate(std::size_t n) {
    if (n > (std::numeric_limits<std::size_t>::max() - kGuardBytes) / sizeof(T))
      throw std::bad_array_new_length();
    return static_cast<T*>(::operator new(n * sizeof(T) + kGuardBytes, kAlign));
  }
  void deallocate(T* p, std::size_t) {
    ::operator delete(p, kAlign);
  }
  template <class U>
  bool operator==(const AlignedAllocator<U>&) const {
    return true;
  }
};

template <class T>
using Column = std::vector<T, AlignedAllocator<T>>;

}  // namespace batchnav
