#include "core/stop_signal.hpp"

#include <signal.h>

#include <atomic>
#include <csignal>
#include <stdexcept>

namespace batchnav {

namespace {

// Lock-free, so that a handler may store it (whichever thread the signal lands on).
std::atomic<int> g_received{0};
static_assert(std::atomic<int>::is_always_lock_free);
std::atomic<bool> g_installed{false};
struct sigaction g_old_int, g_old_term;

extern "C" void on_stop_signal(int sig) {
  int none = 0;
  if (!g_received.compare_exchange_strong(none, sig)) {  // the second one: the default, now
    ::signal(sig, SIG_DFL);
    ::raise(sig);
  }
}

// Installs the handler for `sig`, keeping `old`; a signal the process was started with ignored
// (a background job of a non-interactive shell ignores SIGINT) stays ignored.
void install(int sig, struct sigaction* old) {
  ::sigaction(sig, nullptr, old);
  if (old->sa_handler == SIG_IGN) return;
  struct sigaction sa = {};
  sa.sa_handler = on_stop_signal;
  sigemptyset(&sa.sa_mask);
  sigaddset(&sa.sa_mask, SIGINT);  // one handler at a time: a second signal waits for it
  sigaddset(&sa.sa_mask, SIGTERM);
  sa.sa_flags = SA_RESTART;  // reads and writes in progress go on rather than fail with EINTR
  ::sigaction(sig, &sa, nullptr);
}

}  // namespace

StopSignals::StopSignals() {
  if (g_installed.exchange(true)) throw std::logic_error("StopSignals: one object at a time");
  g_received = 0;
  install(SIGINT, &g_old_int);
  install(SIGTERM, &g_old_term);
}

StopSignals::~StopSignals() {
  ::sigaction(SIGINT, &g_old_int, nullptr);
  ::sigaction(SIGTERM, &g_old_term, nullptr);
  g_installed = false;
}

int StopSignals::received() {
  return g_received;
}

const char* StopSignals::name(int signal) {
  return signal == SIGINT ? "SIGINT" : signal == SIGTERM ? "SIGTERM" : "a signal";
}

}  // namespace batchnav
