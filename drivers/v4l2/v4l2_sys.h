#pragma once
// The one seam between the V4L2 driver and the kernel: every syscall the driver makes goes
// through a V4l2Sys, with the kernel's calling convention (-1 and errno on failure, the
// kernel's structs from <linux/videodev2.h>). kernelV4l2() is the real thing; the tests and
// the emulated live source put a V4l2Emulator (v4l2_emulator.h) behind the same driver code.
#include <poll.h>
#include <sys/types.h>

#include <cstddef>

namespace trocar {

class V4l2Sys {
 public:
  virtual ~V4l2Sys() = default;
  virtual int open(const char* path, int flags) = 0;
  virtual int close(int fd) = 0;
  virtual int ioctl(int fd, unsigned long request, void* arg) = 0;
  virtual void* mmap(size_t length, int prot, int flags, int fd, off_t offset) = 0;
  virtual int munmap(void* addr, size_t length) = 0;
  virtual int poll(pollfd* fds, nfds_t n, int timeout_ms) = 0;
};

/// The kernel's open/close/ioctl/mmap/munmap/poll.
V4l2Sys& kernelV4l2();

/// ioctl retried while it fails with EINTR (a signal arrived), as the V4L2 API asks.
int xioctl(V4l2Sys& sys, int fd, unsigned long request, void* arg);

}  // namespace trocar
