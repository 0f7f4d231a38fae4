#pragma once
// A MetaMotion S on USB, for tests: a pty whose slave stands for /dev/ttyACM*, and a stable
// symlink (in a temp dir) to the current slave standing for /dev/serial/by-id/.... A thread
// reads the master, deframes the host's commands (usb_framing.h) and hands them to an
// EmulatedPeripheral (board_emulator.h), answers "?\n" with the identity line, and writes the
// peripheral's notifications framed when advance() says they are due. unplug() closes the pty
// (the link's reads see EIO / POLLHUP) and removes the symlink; replug() opens a new pty and
// points the symlink at it. Faults: garbage bytes, frames split across writes.
#include <chrono>
#include <condition_variable>
#include <cstddef>
#include <cstdint>
#include <memory>
#include <mutex>
#include <string>
#include <thread>
#include <vector>

#include "drivers/metamotion/board_emulator.h"
#include "drivers/metamotion/usb_framing.h"

namespace trocar {

struct PtyBoardOptions {
  bool answer_identity = true;  ///< false: silent on "?\n" (a tty that is not a MetaMotion S)
  std::string hardware = "0.1";
  /// "" : "MbientLab MetaMotionS <model> <hardware> <firmware> <MAC without colons>".
  std::string identity_line;
  /// Bytes per second the board sends at most (0: as fast as the pty takes them). 100 000 is
  /// 1 000 000 baud 8N1; a real CDC ACM port is not held to its nominal baud.
  double bytes_per_s = 0;
};

struct PtyBoardCounters {
  uint64_t identify_requests = 0, commands = 0, packets_sent = 0, bytes_written = 0;
  uint64_t malformed = 0, plugs = 0;
};

class PtyBoard {
 public:
  PtyBoard(std::shared_ptr<EmulatedPeripheral> peripheral, PtyBoardOptions options = {});
  ~PtyBoard();
  PtyBoard(const PtyBoard&) = delete;
  PtyBoard& operator=(const PtyBoard&) = delete;

  /// The stable name (a symlink to the current slave; absent while unplugged).
  const std::string& path() const { return link_path_; }
  std::string slavePath() const;
  std::string identityLine() const;

  void unplug();  ///< returns once the pty is closed and the symlink gone
  void replug();  ///< returns once the new pty is open and the symlink points at it
  /// Raw bytes written before the next notifications.
  void injectGarbage(const std::vector<uint8_t>& bytes);
  /// Writes what is queued at most chunk bytes at a time, pausing between (0: whole).
  void splitWrites(size_t chunk);

  PtyBoardCounters counters() const;
  /// Waits up to timeout_ms for pred(counters()); true if it held.
  template <class Pred>
  bool waitFor(Pred&& pred, int timeout_ms) const {
    std::unique_lock<std::mutex> lock(mutex_);
    return changed_.wait_for(lock, std::chrono::milliseconds(timeout_ms),
                             [&] { return pred(counters_); });
  }

 private:
  enum class Request : uint8_t { kNone, kUnplug, kReplug, kStop };
  void run();
  void request(Request r);
  void handleRequest(Request r);
  void openPty();
  void closePty();
  void onBytes(const uint8_t* bytes, size_t n, int64_t now_ns);
  void advance(int64_t now_ns);
  void flush();
  int64_t pollTimeoutNs(int64_t now_ns, size_t split) const;
  void wake() const;
  template <class F>
  void update(F&& f) {
    std::lock_guard<std::mutex> lock(mutex_);
    f(counters_);
    changed_.notify_all();
  }

  std::shared_ptr<EmulatedPeripheral> peripheral_;
  PtyBoardOptions options_;
  std::string dir_, link_path_, slave_path_;
  int master_ = -1, slave_ = -1, wake_fd_ = -1;
  std::vector<uint8_t> out_;  ///< bytes waiting for the master (board thread only)
  std::vector<MwPacket> due_;
  UsbDeframer deframer_;
  uint8_t last_plain_ = 0;  ///< last byte seen between frames, for "?\n"
  double credit_ = 0;       ///< bytes the rate limit allows now
  int64_t credit_at_ns_ = 0;

  mutable std::mutex mutex_;
  mutable std::condition_variable changed_;
  Request request_ = Request::kNone;
  std::vector<uint8_t> garbage_;
  size_t split_ = 0;
  PtyBoardCounters counters_;
  std::thread thread_;
};

}  // namespace trocar
