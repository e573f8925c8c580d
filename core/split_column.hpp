// SplitColumn: a per-instance column stored in parts of consecutive instances, one part per
// thread share of the step, with kPartGapBytes that nothing uses after each part.
//
// Why: on two threads the step's shares meet in the middle of every column, and one core's
// hardware prefetcher, running on past the end of its share, pulls the other core's first lines
// over; every one of them then has to be taken back (measured with
// build/bench/batchnav_chunk_times: the first chunks of the second share ran at 2-3 x their usual
// time; docs/BENCHMARKS.md). The gap keeps the shares' lines apart, as separate allocations
// would, while the column stays one allocation with one index space.
//
// Element k (row k / width) is always at the same logical index; operator[] maps it. A loop over
// instances of one part reads part_data(p)[k] with the same global k: the pointer is shifted by
// p * kPartGapBytes, the same number of bytes in every column. The exported blocks (obs, action,
// reward, ...) stay plain contiguous Columns: learners read them whole.
//
// Under AddressSanitizer the gaps are poisoned, so an index that lands in one is reported.
#pragma once

#include <algorithm>
#include <cstddef>
#include <cstdint>
#include <cstring>
#include <limits>
#include <utility>

#include "core/aligned.hpp"

#if defined(__SANITIZE_ADDRESS__)
#include <sanitizer/asan_interface.h>
#define BATCHNAV_POISON(p, n) ASAN_POISON_MEMORY_REGION(p, n)
#define BATCHNAV_UNPOISON(p, n) ASAN_UNPOISON_MEMORY_REGION(p, n)
#else
#define BATCHNAV_POISON(p, n) ((void)(p), (void)(n))
#define BATCHNAV_UNPOISON(p, n) ((void)(p), (void)(n))
#endif

namespace batchnav {

inline constexpr std::size_t kPartGapBytes = 4096;

// q = k / d for 32-bit k and d >= 2 with one 64 x 64 -> 128-bit multiply (Lemire, Kaser and
// Kurz, "Faster remainder by direct computation", 2019: exact for every 32-bit k).
class FastDiv32 {
 public:
  FastDiv32() = default;
  explicit FastDiv32(uint32_t d) : m_(d > 1 ? ~uint64_t(0) / d + 1 : 0), d_(d) {}
  uint32_t operator()(uint32_t k) const {
    if (d_ <= 1) return d_ == 1 ? k : 0;
    __extension__ typedef unsigned __int128 u128;
    return uint32_t((u128(m_) * k) >> 64);
  }

 private:
  uint64_t m_ = 0;
  uint32_t d_ = 0;
};

template <class T>
class SplitColumn {
  static_assert(kPartGapBytes % sizeof(T) == 0 && kPartGapBytes % 64 == 0);

 public:
  using value_type = T;
  static constexpr std::size_t kGap = kPartGapBytes / sizeof(T);  // elements

  SplitColumn() = default;
  SplitColumn(SplitColumn&& o) noexcept { *this = std::move(o); }
  SplitColumn& operator=(SplitColumn&& o) noexcept {
    if (this == &o) return *this;
    unpoison();
    data_ = std::move(o.data_);
    rows_ = o.rows_, width_ = o.width_, part_rows_ = o.part_rows_, parts_ = o.parts_;
    div_ = o.div_, div_wide_ = o.div_wide_;
    o.data_.clear();  // the moved-from column is empty
    o.rows_ = o.width_ = o.part_rows_ = 0, o.parts_ = 1, o.div_wide_ = false;
    return *this;
  }
  SplitColumn(const SplitColumn& o) { *this = o; }
  SplitColumn& operator=(const SplitColumn& o) {
    if (this != &o) *this = o.reparted(o.part_rows_);
    return *this;
  }
  ~SplitColumn() { unpoison(); }

  // rows x width elements, all `value`, in parts of part_rows rows (0, or >= rows: one part).
  void assign(std::size_t rows, std::size_t width, std::size_t part_rows, T value) {
    layout(rows, width, part_rows);
    for_each_part_mut([&](T* p, std::size_t count) { std::fill(p, p + count, value); });
  }
  // The same elements in parts of part_rows rows. reparted() leaves this column as it is (and
  // throws std::bad_alloc if the new one cannot be allocated).
  SplitColumn reparted(std::size_t part_rows) const {
    SplitColumn out;
    out.layout(rows_, width_, part_rows);
    out.for_each_part([&](const T*, std::size_t count, std::size_t first) {
      copy_range(first, count, out.part_begin(first));
    });
    return out;
  }
  void repart(std::size_t part_rows) {
    if (normal(part_rows) != part_rows_) *this = reparted(part_rows);
  }

  std::size_t size() const { return rows_ * width_; }  // elements
  bool empty() const { return size() == 0; }
  std::size_t part_rows() const { return part_rows_; }
  std::size_t parts() const { return parts_; }

  T& operator[](std::size_t k) { return data_.data()[k + gap_before(k)]; }
  const T& operator[](std::size_t k) const { return data_.data()[k + gap_before(k)]; }
  // Row r's width elements, contiguous.
  T* row(std::size_t r) { return data_.data() + r * width_ + gap_before(r * width_); }
  const T* row(std::size_t r) const { return data_.data() + r * width_ + gap_before(r * width_); }
  // p with p[k] = element k for every element k of part `part`. (No bounds check: a branch here
  // keeps GCC from vectorising the reward loop.)
  T* part_data(std::size_t part) { return data_.data() + part * kGap; }
  const T* part_data(std::size_t part) const { return data_.data() + part * kGap; }

  void fill(T value) {
    for_each_part_mut([&](T* p, std::size_t count) { std::fill(p, p + count, value); });
  }
  // f(pointer, count, first element) for each part, in order (none for an empty column).
  template <class F>
  void for_each_part(F&& f) const {
    const std::size_t per = part_rows_ * width_;
    for (std::size_t q = 0; q < parts_ && !empty(); ++q) {
      const std::size_t first = q * per, count = std::min(per, size() - first);
      f(data_.data() + first + q * kGap, count, first);
    }
  }
  // Elements [first, first + count) to out (contiguous), across parts.
  void copy_range(std::size_t first, std::size_t count, T* out) const {
    const std::size_t per = part_rows_ * width_;
    while (count > 0) {
      const std::size_t in_part = std::min(count, per - first % per);
      std::memcpy(out, data_.data() + first + gap_before(first), in_part * sizeof(T));
      out += in_part, first += in_part, count -= in_part;
    }
  }
  // The elements in index order to or from size() * sizeof(T) bytes.
  void copy_to(void* out) const {
    for_each_part([&](const T* p, std::size_t count, std::size_t first) {
      std::memcpy(static_cast<char*>(out) + first * sizeof(T), p, count * sizeof(T));
    });
  }
  void copy_from(const void* in) {
    for_each_part([&](const T*, std::size_t count, std::size_t first) {
      std::memcpy(part_begin(first), static_cast<const char*>(in) + first * sizeof(T),
                  count * sizeof(T));
    });
  }

 private:
  std::size_t normal(std::size_t part_rows) const {
    return part_rows == 0 || part_rows >= rows_ ? rows_ : part_rows;
  }
  std::size_t gap_before(std::size_t k) const {
    if (parts_ <= 1) return 0;
    return (div_wide_ ? k / (part_rows_ * width_) : div_(uint32_t(k))) * kGap;
  }
  T* part_begin(std::size_t first) { return data_.data() + first + gap_before(first); }
  template <class F>
  void for_each_part_mut(F&& f) {
    for_each_part(
        [&](const T*, std::size_t count, std::size_t first) { f(part_begin(first), count); });
  }
  void layout(std::size_t rows, std::size_t width, std::size_t part_rows) {
    unpoison();
    rows_ = rows, width_ = width;
    part_rows_ = normal(part_rows);
    // A column of width 0 (no moving obstacles, stages or zones) keeps its gaps too, so that
    // part_data(part) is inside the allocation for every part.
    parts_ = rows_ == 0 ? 1 : (rows_ + part_rows_ - 1) / part_rows_;
    const std::size_t per = part_rows_ * width_;
    div_wide_ =
        size() > std::numeric_limits<uint32_t>::max() || per > std::numeric_limits<uint32_t>::max();
    div_ = FastDiv32(div_wide_ ? 1 : uint32_t(per));
    data_.assign(size() + (parts_ - 1) * kGap, T{});
    poison();
  }
  // The gaps after every part but the last.
  void poison() {
    for (std::size_t q = 0; q + 1 < parts_; ++q)
      BATCHNAV_POISON(data_.data() + (q + 1) * part_rows_ * width_ + q * kGap, kPartGapBytes);
  }
  void unpoison() {
    if (!data_.empty()) BATCHNAV_UNPOISON(data_.data(), data_.size() * sizeof(T));
  }

  Column<T> data_;
  std::size_t rows_ = 0, width_ = 0, part_rows_ = 0, parts_ = 1;
  FastDiv32 div_;
  bool div_wide_ = false;
};

}  // namespace batchnav
