#include "tests/lookalike/private_bus.h"

#include <fcntl.h>
#include <poll.h>
#include <signal.h>
#include <spawn.h>
#include <sys/wait.h>
#include <unistd.h>

#include <cerrno>
#include <cstdlib>
#include <cstring>
#include <filesystem>
#include <fstream>

extern char** environ;

namespace trocar {
namespace {

constexpr const char* kDaemon = "/usr/bin/dbus-daemon";

std::string configText(const std::string& dir, const PrivateBusOptions& o) {
  std::string deny = o.deny_send_to_bluez ? "    <deny send_destination=\"org.bluez\"/>\n" : "";
  return "<!DOCTYPE busconfig PUBLIC \"-//freedesktop//DTD D-BUS Bus Configuration 1.0//EN\"\n"
         " \"http://www.freedesktop.org/standards/dbus/1.0/busconfig.dtd\">\n"
         "<busconfig>\n"
         "  <listen>unix:path=" +
         dir +
         "/bus</listen>\n"
         "  <auth>EXTERNAL</auth>\n"
         "  <policy context=\"default\">\n"
         "    <allow user=\"*\"/>\n"
         "    <allow own=\"*\"/>\n"
         "    <allow send_destination=\"*\" eavesdrop=\"true\"/>\n"
         "    <allow eavesdrop=\"true\"/>\n" +
         deny +
         "  </policy>\n"
         "</busconfig>\n";
}

// Reads the address line the daemon prints on fd, waiting at most 5 s.
std::string readAddress(int fd) {
  std::string line;
  for (;;) {
    pollfd p{fd, POLLIN, 0};
    if (::poll(&p, 1, 5000) <= 0) return {};
    char buf[256];
    ssize_t n = ::read(fd, buf, sizeof buf);
    if (n <= 0) return {};
    line.append(buf, static_cast<size_t>(n));
    if (auto nl = line.find('\n'); nl != std::string::npos) return line.substr(0, nl);
  }
}

}  // namespace

bool PrivateBus::available() { return ::access(kDaemon, X_OK) == 0; }

PrivateBus::PrivateBus(PrivateBusOptions options) {
  char tmpl[] = "/tmp/trocar-bus-XXXXXX";
  if (!::mkdtemp(tmpl)) {
    error_ = std::string("mkdtemp: ") + std::strerror(errno);
    return;
  }
  dir_ = tmpl;
  const std::string config = dir_ + "/bus.conf";
  std::ofstream(config) << configText(dir_, options);
  if (!launch(config)) return;
  if (const char* old = std::getenv("DBUS_SYSTEM_BUS_ADDRESS")) {
    had_env_ = true;
    saved_env_ = old;
  }
  ::setenv("DBUS_SYSTEM_BUS_ADDRESS", address_.c_str(), 1);
}

bool PrivateBus::launch(const std::string& config_path) {
  int fds[2];
  if (::pipe2(fds, O_CLOEXEC) != 0) {
    error_ = std::string("pipe2: ") + std::strerror(errno);
    return false;
  }
  posix_spawn_file_actions_t actions;
  posix_spawn_file_actions_init(&actions);
  posix_spawn_file_actions_adddup2(&actions, fds[1], 3);  // dup2 clears FD_CLOEXEC on fd 3
  std::string config_arg = "--config-file=" + config_path;
  char* argv[] = {const_cast<char*>(kDaemon), const_cast<char*>("--nofork"),
                  const_cast<char*>("--print-address=3"), config_arg.data(), nullptr};
  int rc = ::posix_spawn(&pid_, kDaemon, &actions, nullptr, argv, environ);
  posix_spawn_file_actions_destroy(&actions);
  ::close(fds[1]);
  if (rc != 0) {
    pid_ = -1;
    ::close(fds[0]);
    error_ = std::string("spawning dbus-daemon: ") + std::strerror(rc);
    return false;
  }
  address_ = readAddress(fds[0]);
  ::close(fds[0]);
  if (address_.empty()) error_ = "dbus-daemon printed no address within 5 s";
  return !address_.empty();
}

PrivateBus::~PrivateBus() {
  if (ok()) {
    if (had_env_) {
      ::setenv("DBUS_SYSTEM_BUS_ADDRESS", saved_env_.c_str(), 1);
    } else {
      ::unsetenv("DBUS_SYSTEM_BUS_ADDRESS");
    }
  }
  if (pid_ > 0) {
    ::kill(pid_, SIGTERM);
    int status = 0;
    while (::waitpid(pid_, &status, 0) < 0 && errno == EINTR) {
    }
  }
  if (!dir_.empty()) {
    std::error_code ec;
    std::filesystem::remove_all(dir_, ec);
  }
}

}  // namespace trocar
