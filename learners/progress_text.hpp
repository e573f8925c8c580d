// The numbers of progress lines (the trainer's and the sweep's): counts as 1.2k / 3.45M and
// durations as 1m05s / 2h10m.
#pragma once

#include <cmath>
#include <cstdio>
#include <string>

namespace batchnav {

inline std::string human(double v) {
  char b[32];
  if (v >= 1e6)
    std::snprintf(b, sizeof b, "%.2fM", v / 1e6);
  else if (v >= 1e3)
    std::snprintf(b, sizeof b, "%.1fk", v / 1e3);
  else
    std::snprintf(b, sizeof b, "%.0f", v);
  return b;
}

inline std::string clock_text(double s) {
  char b[32];
  if (!std::isfinite(s) || s < 0) return "?";
  const int t = int(s + 0.5);
  if (t >= 3600)
    std::snprintf(b, sizeof b, "%dh%02dm", t / 3600, (t / 60) % 60);
  else
    std::snprintf(b, sizeof b, "%dm%02ds", t / 60, t % 60);
  return b;
}

}  // namespace batchnav
