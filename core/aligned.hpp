// 64-byte aligned std::vector storage for the structure-of-arrays columns.
#pragma once

#include <cstddef>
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
  T* allocate(std::size_t n) { return static_cast<T*>(::operator new(n * sizeof(T), kAlign)); }
  void deallocate(T* p, std::size_t) { ::operator delete(p, kAlign); }
  template <class U>
  bool operator==(const AlignedAllocator<U>&) const {
    return true;
  }
};

template <class T>
using Column = std::vector<T, AlignedAllocator<T>>;

}  // namespace batchnav
