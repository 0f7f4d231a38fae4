#include "drivers/metamotion/emulated_link.h"

#include <algorithm>
#include <chrono>
#include <vector>

#include "core/rt/clock.h"

namespace trocar {

class EmulatedLink final : public MetaWearLink {
 public:
  EmulatedLink(std::shared_ptr<EmulatedBoard> board, uint64_t generation)
      : board_(std::move(board)), generation_(generation) {
    due_.reserve(64);
  }
  ~EmulatedLink() override {
    std::lock_guard<std::mutex> lk(board_->mu_);
    if (board_->generation_ == generation_) {
      ++board_->generation_;
      board_->peripheral_->disconnect();
    }
  }

  void write(const uint8_t* data, size_t size) override {
    std::lock_guard<std::mutex> lk(board_->mu_);
    check();
    board_->peripheral_->command(data, size, monotonicNs());
    board_->cv_.notify_all();  // a reply may be due now
  }

  bool read(LinkPacket* p, int timeout_ms) override {
    const int64_t deadline = monotonicNs() + int64_t{timeout_ms} * 1'000'000;
    std::unique_lock<std::mutex> lk(board_->mu_);
    for (;;) {
      check();
      if (next_ < due_.size()) {
        const MwPacket& m = due_[next_++];
        p->size = static_cast<uint8_t>(std::min<size_t>(m.size, kMaxPacket));
        std::copy_n(m.data.begin(), p->size, p->data);
        p->t_ns = monotonicNs();
        return true;
      }
      due_.clear();
      next_ = 0;
      const int64_t now = monotonicNs();
      board_->peripheral_->advance(now, &due_);
      if (!due_.empty()) continue;
      const int64_t wake = std::min(deadline, board_->peripheral_->nextEventNs());
      if (now >= deadline) return false;
      board_->cv_.wait_for(lk, std::chrono::nanoseconds(std::max<int64_t>(wake - now, 0)));
    }
  }

  LinkDeviceInfo deviceInfo() override {
    std::lock_guard<std::mutex> lk(board_->mu_);
    LinkDeviceInfo i;
    i.manufacturer = "MbientLab Inc (emulated)";
    i.model_number = board_->peripheral_->modelNumber();
    i.firmware = board_->peripheral_->firmware();
    i.serial = board_->address_;
    return i;
  }

  std::string describe() const override { return "emulated " + board_->address_; }

 private:
  void check() const {
    if (board_->generation_ != generation_)
      throw LinkError(LinkFault::kLost, "the board dropped the connection");
  }

  std::shared_ptr<EmulatedBoard> board_;
  uint64_t generation_;
  std::vector<MwPacket> due_;
  size_t next_ = 0;
};

EmulatedBoard::EmulatedBoard(std::shared_ptr<EmulatedPeripheral> peripheral, std::string address)
    : peripheral_(std::move(peripheral)), address_(std::move(address)) {}

std::unique_ptr<MetaWearLink> EmulatedBoard::connect() {
  std::lock_guard<std::mutex> lk(mu_);
  if (!in_range_) throw LinkError(LinkFault::kNotFound, "board " + address_ + " not in range");
  if (refuse_next_) {
    refuse_next_ = false;
    throw LinkError(LinkFault::kRefused, "board " + address_ + " refused the connection");
  }
  ++generation_;
  ++connections_;
  return std::make_unique<EmulatedLink>(shared_from_this(), generation_);
}

void EmulatedBoard::setInRange(bool yes) {
  std::lock_guard<std::mutex> lk(mu_);
  in_range_ = yes;
  if (!yes) {
    ++generation_;
    peripheral_->disconnect();
  }
  cv_.notify_all();
}

void EmulatedBoard::dropConnection() {
  std::lock_guard<std::mutex> lk(mu_);
  ++generation_;
  peripheral_->disconnect();
  cv_.notify_all();
}

void EmulatedBoard::refuseNextConnect() {
  std::lock_guard<std::mutex> lk(mu_);
  refuse_next_ = true;
}

void EmulatedBoard::with(const std::function<void(EmulatedPeripheral&)>& f) {
  std::lock_guard<std::mutex> lk(mu_);
  f(*peripheral_);
  cv_.notify_all();
}

uint64_t EmulatedBoard::connections() const {
  std::lock_guard<std::mutex> lk(mu_);
  return connections_;
}

}  // namespace trocar
