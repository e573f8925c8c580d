#include "core/memory.hpp"

#include <unistd.h>

#include <cstdio>
#include <fstream>
#include <sstream>
#include <string>

#include "core/config.hpp"

namespace batchnav {

std::string gib_text(double bytes) {
  char b[32];
  std::snprintf(b, sizeof b, "%.1f", bytes / double(1ull << 30));
  return b;
}

namespace {

std::string message(double bytes, const std::string& what, double available) {
  std::string m = what + " needs about " + gib_text(bytes) + " GiB";
  if (available > 0)
    return m + ", more than the " + gib_text(available) + " GiB this machine has available";
  return m + ", more than this machine can allocate";
}

}  // namespace

double available_memory_bytes() {
  std::ifstream in("/proc/meminfo");
  std::string line;
  double kib = 0;
  bool known = false;
  while (std::getline(in, line)) {
    std::istringstream ls(line);
    std::string key;
    double v = 0;
    if (!(ls >> key >> v)) continue;
    if (key == "MemAvailable:") known = true;
    if (key == "MemAvailable:" || key == "SwapFree:") kib += v;
  }
  if (known) return kib * 1024.0;
  const long pages = sysconf(_SC_AVPHYS_PAGES), page = sysconf(_SC_PAGESIZE);
  return pages > 0 && page > 0 ? double(pages) * double(page) : 0.0;
}

void check_memory(double bytes, const std::string& what) {
  const double available = available_memory_bytes();
  if (available > 0 && bytes > available) throw ConfigError(message(bytes, what, available));
}

void memory_fail(double bytes, const std::string& what) {
  throw ConfigError(message(bytes, what, available_memory_bytes()));
}

}  // namespace batchnav
