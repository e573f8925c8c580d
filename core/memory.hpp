// Memory estimates checked before a large allocation: a size within its key's range may still
// need more memory than the machine has (e.g. ddpg.buffer = 2^32 transitions), and a run that
// learns this from std::bad_alloc, possibly after minutes of work, cannot say which setting
// asked for it. Each owner of a large block estimates its bytes from its settings and calls
// check_memory() with the keys that drive the size; the message gives the estimate and what
// the machine has available.
#pragma once

#include <cstdint>
#include <string>

namespace batchnav {

// Bytes this process can still allocate and touch: MemAvailable plus SwapFree of
// /proc/meminfo (or the available physical pages where that file cannot be read); 0 when
// neither is known.
double available_memory_bytes();

// `bytes` in GiB with one decimal, e.g. "3.5".
std::string gib_text(double bytes);

// Throws ConfigError "<what> needs about X GiB, more than the Y GiB this machine has
// available" when `bytes` exceeds available_memory_bytes(). `what` names the keys and values
// that drive the size, e.g. "ddpg.buffer = 4294967296 (replay memory)". No check when the
// available memory is unknown.
void check_memory(double bytes, const std::string& what);

// The same message for an allocation that failed anyway (std::bad_alloc): the estimate may be
// low, or other processes took the memory in the meantime.
[[noreturn]] void memory_fail(double bytes, const std::string& what);

}  // namespace batchnav
