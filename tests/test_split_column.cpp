// core/split_column.hpp: a SplitColumn holds the same elements as a plain vector for any parts,
// through every accessor, with a gap of kPartGapBytes between parts; FastDiv32 divides exactly.
#include <gtest/gtest.h>

#include <cstdint>
#include <limits>
#include <string>
#include <utility>
#include <vector>

#include "core/rng.hpp"
#include "core/split_column.hpp"

using namespace batchnav;

TEST(FastDiv32, MatchesIntegerDivision) {
  const uint32_t kMax = std::numeric_limits<uint32_t>::max();
  std::vector<uint32_t> divisors = {
      1,        2,        3,   7, 16, 63, 64, 640, 1000, 2048, 4095, 65537, (1u << 31) - 1,
      1u << 31, kMax - 1, kMax};
  std::vector<uint32_t> numerators = {0, 1, 2, 63, 64, 65, 1023, 1024, 99999, kMax - 1, kMax};
  CounterRng rng(stream_key(0xd1, 0));
  for (int k = 0; k < 200; ++k) divisors.push_back(uint32_t(rng.next_u64() >> (33 + k % 30)) + 1);
  for (int k = 0; k < 200; ++k) numerators.push_back(uint32_t(rng.next_u64()));
  for (uint32_t d : divisors) {
    const FastDiv32 div(d);
    for (uint32_t k : numerators) ASSERT_EQ(div(k), k / d) << k << " / " << d;
    // Around the multiples of d, where a rounding error would show first.
    for (uint64_t m = d; m <= kMax && m < uint64_t(d) * 40; m += d)
      for (uint64_t k : {m - 1, m, m + 1}) {
        if (k > kMax) continue;
        ASSERT_EQ(div(uint32_t(k)), uint32_t(k) / d) << k << " / " << d;
      }
  }
}

namespace {

// The column filled with distinct values, checked against the same values in a vector.
template <class T>
void check_layout(size_t rows, size_t width, size_t part_rows) {
  const std::string at = std::to_string(rows) + " rows x " + std::to_string(width) + ", parts of " +
                         std::to_string(part_rows);
  SplitColumn<T> c;
  c.assign(rows, width, part_rows, T(7));
  ASSERT_EQ(c.size(), rows * width) << at;
  for (size_t k = 0; k < c.size(); ++k) ASSERT_EQ(c[k], T(7)) << at;
  std::vector<T> want(rows * width);
  for (size_t k = 0; k < want.size(); ++k) want[k] = T(k * 3 + 1), c[k] = want[k];
  for (size_t k = 0; k < want.size(); ++k) ASSERT_EQ(c[k], want[k]) << at << " element " << k;
  const size_t per = c.part_rows() * width;
  for (size_t r = 0; r < rows; ++r)
    for (size_t j = 0; j < width; ++j) ASSERT_EQ(c.row(r)[j], want[r * width + j]) << at;
  // part_data(p)[k] for every element k of part p.
  for (size_t k = 0; k < want.size(); ++k) ASSERT_EQ(c.part_data(k / per)[k], want[k]) << at;
  // The parts are apart by the gap, the elements of one part contiguous.
  if (c.parts() > 1) {
    EXPECT_EQ(&c[per] - &c[per - 1], std::ptrdiff_t(1 + SplitColumn<T>::kGap)) << at;
    EXPECT_EQ(&c[per - 1] - &c[0], std::ptrdiff_t(per - 1)) << at;
    EXPECT_EQ(size_t(reinterpret_cast<const char*>(c.part_data(1)) -
                     reinterpret_cast<const char*>(c.part_data(0))),
              kPartGapBytes)
        << at;
  }
  // for_each_part: every element once, in order.
  size_t next = 0;
  c.for_each_part([&](const T* p, size_t count, size_t first) {
    EXPECT_EQ(first, next) << at;
    for (size_t k = 0; k < count; ++k) EXPECT_EQ(p[k], want[first + k]) << at;
    next = first + count;
  });
  EXPECT_EQ(next, want.size()) << at;
  // Bytes out and back in, through another layout.
  std::vector<T> bytes(want.size());
  c.copy_to(bytes.data());
  EXPECT_EQ(bytes, want) << at;
  SplitColumn<T> d;
  d.assign(rows, width, part_rows == 0 ? 3 : 0, T(0));
  d.copy_from(bytes.data());
  for (size_t k = 0; k < want.size(); ++k) ASSERT_EQ(d[k], want[k]) << at;
  // A new split keeps the elements; a copy is equal.
  for (size_t p : {size_t(1), size_t(5), size_t(0), rows / 2 + 1, size_t(2)}) {
    c.repart(p);
    for (size_t k = 0; k < want.size(); ++k)
      ASSERT_EQ(c[k], want[k]) << at << ", then parts of " << p;
  }
  const SplitColumn<T> copy = c;
  for (size_t k = 0; k < want.size(); ++k) ASSERT_EQ(copy[k], want[k]) << at << " (copy)";
  // reparted() leaves its source as it was; a moved-from column is empty.
  const size_t parts_before = c.parts();
  SplitColumn<T> other = c.reparted(c.parts() > 1 ? 0 : 1);
  EXPECT_EQ(c.parts(), parts_before) << at;
  for (size_t k = 0; k < want.size(); ++k) ASSERT_EQ(other[k], want[k]) << at << " (reparted)";
  SplitColumn<T> moved = std::move(other);
  EXPECT_TRUE(other.empty()) << at;
  EXPECT_EQ(moved.size(), want.size()) << at;
  c.fill(T(2));
  for (size_t k = 0; k < want.size(); ++k) ASSERT_EQ(c[k], T(2)) << at;
}

}  // namespace

TEST(SplitColumn, SameElementsForAnyParts) {
  for (size_t rows : {size_t(1), size_t(2), size_t(17), size_t(64), size_t(200)})
    for (size_t width : {size_t(1), size_t(3), size_t(16)})
      for (size_t part_rows : {size_t(0), size_t(1), size_t(16), size_t(48), size_t(64), rows})
        if (part_rows <= rows) {
          check_layout<float>(rows, width, part_rows);
          check_layout<uint8_t>(rows, width, part_rows);
          check_layout<uint64_t>(rows, width, part_rows);
        }
}

TEST(SplitColumn, PartsCoverTheRows) {
  SplitColumn<float> c;
  c.assign(200, 1, 64, 0.0f);
  EXPECT_EQ(c.parts(), 4u);  // 64 + 64 + 64 + 8
  EXPECT_EQ(c.part_rows(), 64u);
  c.repart(0);
  EXPECT_EQ(c.parts(), 1u);
  EXPECT_EQ(c.part_rows(), 200u);
  c.assign(0, 4, 16, 0.0f);
  EXPECT_TRUE(c.empty());
  EXPECT_EQ(c.parts(), 1u);
  c.assign(200, 0, 64, 0.0f);  // width 0 (a world without moving obstacles): still 4 parts
  EXPECT_TRUE(c.empty());
  EXPECT_EQ(c.parts(), 4u);
  c.for_each_part([](const float*, size_t, size_t) { ADD_FAILURE() << "no elements"; });
  c.for_each_part([](const float*, size_t count, size_t) { EXPECT_EQ(count, 0u); });
}
