#include "tests/lookalike/pty_board.h"

#include <fcntl.h>
#include <poll.h>
#include <sys/eventfd.h>
#include <termios.h>
#include <unistd.h>

#include <algorithm>
#include <cerrno>
#include <climits>
#include <cstdlib>
#include <cstring>
#include <ctime>
#include <stdexcept>

namespace trocar {
namespace {

int64_t monotonicNs() {
  timespec ts{};
  clock_gettime(CLOCK_MONOTONIC, &ts);
  return int64_t{ts.tv_sec} * 1'000'000'000 + ts.tv_nsec;
}

[[noreturn]] void fail(const std::string& what) {
  throw std::runtime_error("PtyBoard: " + what + ": " + std::strerror(errno));
}

std::string withoutColons(const std::string& mac) {
  std::string s;
  for (char c : mac) {
    if (c != ':') s += c;
  }
  return s;
}

}  // namespace

PtyBoard::PtyBoard(std::shared_ptr<EmulatedPeripheral> peripheral, PtyBoardOptions options)
    : peripheral_(std::move(peripheral)), options_(std::move(options)) {
  if (options_.identity_line.empty()) {
    options_.identity_line = "MbientLab MetaMotionS " + peripheral_->modelNumber() + " " +
                             options_.hardware + " " + peripheral_->firmware() + " " +
                             withoutColons(peripheral_->mac());
  }
  char tmpl[] = "/tmp/trocar-ptyboard-XXXXXX";
  if (mkdtemp(tmpl) == nullptr) fail("mkdtemp");
  dir_ = tmpl;
  link_path_ = dir_ + "/usb-MbientLab_MetaMotionS_" + withoutColons(peripheral_->mac()) + "-if00";
  wake_fd_ = eventfd(0, EFD_NONBLOCK | EFD_CLOEXEC);
  if (wake_fd_ < 0) fail("eventfd");
  openPty();
  thread_ = std::thread([this] { run(); });
}

PtyBoard::~PtyBoard() {
  request(Request::kStop);
  thread_.join();
  closePty();
  ::close(wake_fd_);
  rmdir(dir_.c_str());
}

std::string PtyBoard::slavePath() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return slave_path_;
}

std::string PtyBoard::identityLine() const { return options_.identity_line; }

PtyBoardCounters PtyBoard::counters() const {
  std::lock_guard<std::mutex> lock(mutex_);
  return counters_;
}

void PtyBoard::unplug() { request(Request::kUnplug); }
void PtyBoard::replug() { request(Request::kReplug); }

void PtyBoard::injectGarbage(const std::vector<uint8_t>& bytes) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    garbage_.insert(garbage_.end(), bytes.begin(), bytes.end());
  }
  wake();
}

void PtyBoard::splitWrites(size_t chunk) {
  {
    std::lock_guard<std::mutex> lock(mutex_);
    split_ = chunk;
  }
  wake();
}

void PtyBoard::wake() const {
  const uint64_t one = 1;
  (void)!::write(wake_fd_, &one, sizeof one);
}

void PtyBoard::request(Request r) {
  std::unique_lock<std::mutex> lock(mutex_);
  changed_.wait(lock, [&] { return request_ == Request::kNone; });
  request_ = r;
  wake();
  if (r != Request::kStop) changed_.wait(lock, [&] { return request_ == Request::kNone; });
}

void PtyBoard::openPty() {
  master_ = posix_openpt(O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (master_ < 0) fail("posix_openpt");
  char name[128] = {};
  if (grantpt(master_) != 0 || unlockpt(master_) != 0 || ptsname_r(master_, name, sizeof name))
    fail("grantpt/unlockpt/ptsname");
  // The board's own slave descriptor keeps the pty up between the host's opens (a master with
  // no slave open reads EIO) and holds the raw mode a real ACM port has.
  slave_ = ::open(name, O_RDWR | O_NOCTTY | O_NONBLOCK | O_CLOEXEC);
  if (slave_ < 0) fail(std::string("open ") + name);
  termios tio{};
  if (tcgetattr(slave_, &tio) != 0) fail("tcgetattr");
  cfmakeraw(&tio);
  if (tcsetattr(slave_, TCSANOW, &tio) != 0) fail("tcsetattr");
  const std::string tmp = link_path_ + ".new";
  unlink(tmp.c_str());
  if (symlink(name, tmp.c_str()) != 0 || rename(tmp.c_str(), link_path_.c_str()) != 0)
    fail("symlink " + link_path_);
  deframer_.reset();
  last_plain_ = 0;
  std::lock_guard<std::mutex> lock(mutex_);
  slave_path_ = name;
  ++counters_.plugs;
}

void PtyBoard::closePty() {
  if (master_ < 0) return;
  unlink(link_path_.c_str());
  ::close(master_);
  ::close(slave_);
  master_ = slave_ = -1;
  out_.clear();
  peripheral_->disconnect();
  std::lock_guard<std::mutex> lock(mutex_);
  slave_path_.clear();
}

void PtyBoard::handleRequest(Request r) {
  if (r == Request::kUnplug) closePty();
  if (r == Request::kReplug && master_ < 0) openPty();
}

int64_t PtyBoard::pollTimeoutNs(int64_t now_ns, size_t split) const {
  constexpr int64_t kIdle = 20'000'000;
  if (master_ < 0) return kIdle;
  // The pause between split writes, or until the rate limit allows more.
  if (!out_.empty() && (split > 0 || options_.bytes_per_s > 0)) return 200'000;
  const int64_t next = peripheral_->nextEventNs();
  if (next == INT64_MAX) return kIdle;
  return std::min(std::max<int64_t>(next - now_ns, 0), kIdle);
}

void PtyBoard::run() {
  for (;;) {
    size_t split = 0;
    Request r = Request::kNone;
    {
      std::lock_guard<std::mutex> lock(mutex_);
      out_.insert(out_.end(), garbage_.begin(), garbage_.end());
      garbage_.clear();
      split = split_;
      r = request_;
    }
    if (r == Request::kStop) return;
    if (r != Request::kNone) {
      handleRequest(r);
      update([&](PtyBoardCounters&) { request_ = Request::kNone; });
      continue;
    }
    pollfd fds[2] = {{wake_fd_, POLLIN, 0}, {master_, POLLIN, 0}};
    if (!out_.empty() && split == 0 && options_.bytes_per_s <= 0) fds[1].events |= POLLOUT;
    const int64_t wait = pollTimeoutNs(monotonicNs(), split);
    const timespec ts{static_cast<time_t>(wait / 1'000'000'000),
                      static_cast<long>(wait % 1'000'000'000)};
    ppoll(fds, master_ >= 0 ? 2 : 1, &ts, nullptr);
    if (fds[0].revents & POLLIN) {
      uint64_t v = 0;
      (void)!::read(wake_fd_, &v, sizeof v);
    }
    if (master_ < 0) continue;
    const int64_t now = monotonicNs();
    if (fds[1].revents & POLLIN) {
      uint8_t buf[512];
      const ssize_t n = ::read(master_, buf, sizeof buf);
      if (n > 0) onBytes(buf, static_cast<size_t>(n), now);
    }
    advance(now);
    flush();
  }
}

void PtyBoard::onBytes(const uint8_t* bytes, size_t n, int64_t now_ns) {
  for (size_t i = 0; i < n; ++i) {
    const uint8_t b = bytes[i];
    if (deframer_.idle() && b != kUsbFrameStart) {
      if (last_plain_ == '?' && b == '\n') {
        if (options_.answer_identity) {
          out_.insert(out_.end(), options_.identity_line.begin(), options_.identity_line.end());
          out_.push_back('\n');
        }
        update([](PtyBoardCounters& c) { ++c.identify_requests; });
      }
      last_plain_ = b;
      continue;
    }
    const uint64_t malformed = deframer_.counters().malformed;
    deframer_.feed(&b, 1, [&](const uint8_t* payload, uint8_t size) {
      peripheral_->command(payload, size, now_ns);
      update([](PtyBoardCounters& c) { ++c.commands; });
    });
    if (deframer_.counters().malformed != malformed)
      update([](PtyBoardCounters& c) { ++c.malformed; });
  }
}

void PtyBoard::advance(int64_t now_ns) {
  if (peripheral_->nextEventNs() > now_ns) return;
  due_.clear();
  peripheral_->advance(now_ns, &due_);
  for (const MwPacket& p : due_) {
    uint8_t frame[kUsbMaxFrame];
    const size_t n = usbFrame(p.data.data(), p.size, frame);
    out_.insert(out_.end(), frame, frame + n);
  }
  if (!due_.empty()) update([&](PtyBoardCounters& c) { c.packets_sent += due_.size(); });
}

void PtyBoard::flush() {
  if (out_.empty()) return;
  size_t chunk = out_.size();
  {
    std::lock_guard<std::mutex> lock(mutex_);
    if (split_ > 0) chunk = std::min(chunk, split_);
  }
  if (options_.bytes_per_s > 0) {
    constexpr double kBurst = 64;  // one USB full-speed bulk packet
    const int64_t now = monotonicNs();
    if (credit_at_ns_ == 0) credit_at_ns_ = now;
    credit_ = std::min(kBurst, credit_ + double(now - credit_at_ns_) * 1e-9 * options_.bytes_per_s);
    credit_at_ns_ = now;
    chunk = std::min(chunk, static_cast<size_t>(credit_));
    if (chunk == 0) return;
  }
  const ssize_t w = ::write(master_, out_.data(), chunk);
  if (w <= 0) return;  // full (the host is not reading): try again after the next poll
  credit_ -= double(w);
  out_.erase(out_.begin(), out_.begin() + w);
  update([&](PtyBoardCounters& c) { c.bytes_written += static_cast<uint64_t>(w); });
}

}  // namespace trocar
