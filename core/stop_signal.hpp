// Ctrl-C and SIGTERM as a request to stop at the next safe point. While a StopSignals object
// lives, the first SIGINT or SIGTERM only sets a flag that the long-running loop polls
// (received()); a second one ends the process at once, as the default action would. The
// previous handlers come back when the object is destroyed. A signal the process was started
// with ignored stays ignored. One object at a time: signal
// dispositions belong to the whole process, so only a program's main loop (the CLI's train, a
// sweep) installs them, never a library call on its own (the Python package keeps its own).
#pragma once

namespace batchnav {

class StopSignals {
 public:
  StopSignals();   // installs the handlers; throws std::logic_error if another object lives
  ~StopSignals();  // restores the previous handlers
  StopSignals(const StopSignals&) = delete;
  StopSignals& operator=(const StopSignals&) = delete;

  // The first signal received (SIGINT or SIGTERM), 0 if none yet.
  static int received();
  static const char* name(int signal);  // "SIGINT", "SIGTERM"
};

}  // namespace batchnav
