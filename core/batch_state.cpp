#include "core/batch_state.hpp"

#include <algorithm>
#include <functional>
#include <memory>
#include <vector>

namespace batchnav {

namespace {
// Instances per part for a request of rows_per_part (0, or n and more: one part of n).
int normal_part_rows(int rows_per_part, int n) {
  return rows_per_part > 0 && rows_per_part < n ? rows_per_part : std::max(n, 1);
}

template <class T>
void assign(Column<T>& c, size_t n, size_t width, size_t) {
  c.assign(n * width, T{});
}
template <class T>
void assign(SplitColumn<T>& c, size_t n, size_t width, size_t part_rows) {
  c.assign(n, width, part_rows, T{});
}

inline void fnv_bytes(uint64_t& h, const unsigned char* p, size_t n) {
  for (size_t i = 0; i < n; ++i) {
    h ^= p[i];
    h *= 0x100000001b3ull;
  }
}
template <class T>
void fnv(uint64_t& h, const Column<T>& c) {
  fnv_bytes(h, reinterpret_cast<const unsigned char*>(c.data()), c.size() * sizeof(T));
}
template <class T>
void fnv(uint64_t& h, const SplitColumn<T>& c) {
  c.for_each_part([&](const T* p, size_t count, size_t) {
    fnv_bytes(h, reinterpret_cast<const unsigned char*>(p), count * sizeof(T));
  });
}

template <class T>
constexpr bool is_split(const SplitColumn<T>*) {
  return true;
}
template <class T>
constexpr bool is_split(const Column<T>*) {
  return false;
}
}  // namespace

int BatchState::width(Width w) const {
  switch (w) {
    case Width::kOne:
      return 1;
    case Width::kAct:
      return kActDim;
    case Width::kObs:
      return obs_dim;
    case Width::kRanges:
      return ranges_stride;
    case Width::kZones:
      return zone_rows ? ranges_stride : 0;
    case Width::kMoving:
      return n_moving;
    case Width::kStages:
      return n_stages;
    case Width::kPoseView:
      return views & kViewPose ? 3 : 0;
    case Width::kTargetView:
      return views & kViewTarget ? 2 : 0;
    case Width::kReadingsView:
      return views & kViewRanges ? n_readings : 0;
  }
  return 0;
}

std::size_t BatchState::bytes_per_instance() const {
  std::size_t bytes = 0;
  for_each_column([&](const ColumnInfo& info, const auto&) {
    bytes += std::size_t(width(info.width)) * info.element_size;
  });
  return bytes;
}

void BatchState::resize(int n_instances, int obs_width, int readings, int moving, int stages,
                        bool zones, int rows_per_part) {
  n = n_instances;
  obs_dim = obs_width;
  n_readings = readings;
  n_moving = moving;
  ranges_stride = (readings + 15) / 16 * 16;
  n_stages = stages;
  zone_rows = zones;
  part_rows = normal_part_rows(rows_per_part, n);
  for_each_column([&](const ColumnInfo& info, auto& c) {
    assign(c, size_t(n), size_t(width(info.width)), size_t(part_rows));
  });
}

void BatchState::repart(int rows_per_part) {
  const int rows = normal_part_rows(rows_per_part, n);
  if (rows == part_rows) return;
  // Every new column first, then the (noexcept) moves: a failed allocation leaves the state as
  // it was.
  std::vector<std::function<void()>> moves;
  for_each_column([&](const ColumnInfo&, auto& c) {
    using C = std::decay_t<decltype(c)>;
    if constexpr (is_split(static_cast<const C*>(nullptr))) {
      auto fresh = std::make_shared<C>(c.reparted(size_t(rows)));
      moves.emplace_back([&c, fresh] { c = std::move(*fresh); });
    }
  });
  for (auto& move : moves) move();
  part_rows = rows;
}

void BatchState::set_views(unsigned mask) {
  mask &= kViewPose | kViewTarget | kViewRanges;
  // Only the blocks whose bit changes are allocated or freed (a block kept stays where it is:
  // its views stay valid). All of them first, then the swaps: a failed allocation leaves the
  // state as it was.
  const unsigned changed = mask ^ views;
  auto fresh = [&](unsigned bit, int w) {
    return Column<float>(changed & bit && mask & bit ? size_t(n) * size_t(w) : 0);
  };
  Column<float> pose = fresh(kViewPose, 3), target = fresh(kViewTarget, 2),
                readings = fresh(kViewRanges, n_readings);
  if (changed & kViewPose) pose_view.swap(pose);
  if (changed & kViewTarget) target_view.swap(target);
  if (changed & kViewRanges) ranges_view.swap(readings);
  views = mask;
}

uint64_t BatchState::hash() const {
  uint64_t h = 0xcbf29ce484222325ull;
  for_each_column([&](const ColumnInfo& info, const auto& c) {
    if (info.flags & kHashed) fnv(h, c);
  });
  return h;
}

}  // namespace batchnav
