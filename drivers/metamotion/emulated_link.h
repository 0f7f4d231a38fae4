#pragma once
// A board in the room without a radio: an EmulatedPeripheral (the board model) that keeps
// running across connections as a real board does, and connect() to make a link to it. The
// daemon's "emulator:NAME" boards and the session's tests use it; the BLE and USB links are
// tested against their own look-alikes (tests/lookalike) hosting the same board model.
// Thread-safe: the link's reader and a test injecting faults may call at once.
#include <condition_variable>
#include <cstdint>
#include <deque>
#include <functional>
#include <memory>
#include <mutex>
#include <string>

#include "drivers/metamotion/board_emulator.h"
#include "drivers/metamotion/metawear_link.h"

namespace trocar {

class EmulatedBoard : public std::enable_shared_from_this<EmulatedBoard> {
 public:
  EmulatedBoard(std::shared_ptr<EmulatedPeripheral> peripheral, std::string address);

  /// A link to the board. Throws LinkError: kNotFound while out of range, kRefused once after
  /// refuseNextConnect().
  std::unique_ptr<MetaWearLink> connect();
  /// Out of range: the current connection is lost and new ones fail until back in range.
  void setInRange(bool yes);
  /// Drops the current connection (the board's radio reset); reconnecting works at once.
  void dropConnection();
  void refuseNextConnect();
  /// Runs f on the peripheral under the board's lock (tests: stall, garbage).
  void with(const std::function<void(EmulatedPeripheral&)>& f);
  const std::string& address() const { return address_; }
  uint64_t connections() const;

 private:
  friend class EmulatedLink;
  std::shared_ptr<EmulatedPeripheral> peripheral_;
  std::string address_;
  mutable std::mutex mu_;
  std::condition_variable cv_;
  uint64_t generation_ = 0;  ///< the current connection's; a link with another is lost
  uint64_t connections_ = 0;
  bool in_range_ = true, refuse_next_ = false;
};

}  // namespace trocar
